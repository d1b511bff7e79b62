<?xml version="1.0" encoding="UTF-8" ?>
<!-- Fast DDS participant defaults for every process `salt` starts (salt_bringup.domain.ros_environment).
     Fast DDS re-announces a participant every 3 s by default: a node whose first announcements came before
     another node was listening was matched only at the next one, so the graph came up 0 to 3 s late,
     at random (the player waits for every link). Announcing every 0.25 s matches every link within a
     fraction of a second. Discovery stays where ROS_AUTOMATIC_DISCOVERY_RANGE puts it (loopback here). -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <participant profile_name="salt_participant" is_default_profile="true">
      <rtps>
        <builtin>
          <discovery_config>
            <leaseDuration><sec>20</sec></leaseDuration>
            <leaseAnnouncement><sec>0</sec><nanosec>250000000</nanosec></leaseAnnouncement>
            <initialAnnouncements>
              <count>10</count>
              <period><sec>0</sec><nanosec>100000000</nanosec></period>
            </initialAnnouncements>
          </discovery_config>
        </builtin>
      </rtps>
    </participant>
  </profiles>
</dds>
