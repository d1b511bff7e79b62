"""KITTI / SemanticKITTI .bin scans -> rosbag2, so real sequences replay through the graph.

With ``--images DIR --calib DIR`` each scan also gets its camera frame (KITTI object layout:
``image_2/NNNNNN.png`` and ``calib/NNNNNN.txt`` with P2, R0_rect and Tr_velo_to_cam, the same
stem as the scan), written as:

* ``/camera/<name>/image_raw``: sensor_msgs/Image (rgb8, or mono8 / mono16 / rgb16 for such PNGs),
* ``/camera/<name>/camera_info``: sensor_msgs/CameraInfo with K = P2[:, :3], R = R0_rect, P = P2,
  D = zeros (KITTI images are already rectified), distortion_model plumb_bob,
* ``/tf_static``: the camera's pose in the LiDAR frame.

Both camera messages carry the scan's stamp and frame_id ``camera_<name>_optical``.

TF direction: parent = the LiDAR frame (the cloud's frame_id), child = the camera optical frame,
and the transform is T_lidar_camera = inverse(Tr_velo_to_cam): it maps camera coordinates to
LiDAR coordinates (tf2's convention: the child's pose in the parent). A LiDAR point X therefore
projects into the image as KITTI documents it: ``pixel ~ P · [R · inverse(T_lidar_camera) · X; 1]``
(= P2 · R0_rect · Tr_velo_to_cam · X). The transform is written once at the first scan and again
at the stamp of any later scan whose calibration differs (KITTI object frames come from
different drives); as in tf2, the later transform replaces the earlier one.
"""

from __future__ import annotations

import argparse
import struct
import zlib
from pathlib import Path

import numpy as np

from salt_common.bag import BagWriter
from salt_common.pointcloud import structured
from salt_common.typestore import make_header, make_pointcloud2, msg_class, tf_message

KITTI_TOPIC = "/lidar/velodyne/points"
IMAGE = "sensor_msgs/msg/Image"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def image_topic(camera: str) -> str:
    return f"/camera/{camera}/image_raw"


def info_topic(camera: str) -> str:
    return f"/camera/{camera}/camera_info"


def optical_frame(camera: str) -> str:
    return f"camera_{camera}_optical"


def _unfilter_row(kind: int, line: np.ndarray, prior: np.ndarray, bpp: int) -> np.ndarray:
    """One PNG scanline undone (filters: 0 none, 1 sub, 2 up, 3 average, 4 paeth)."""
    if kind == 0:
        return line
    if kind == 1:
        return np.cumsum(line.reshape(-1, bpp), axis=0, dtype=np.uint8).reshape(-1)
    if kind == 2:
        return line + prior
    if kind not in (3, 4):
        raise ValueError(f"PNG filter type {kind} is not defined")
    cur = [0] * (len(line) + bpp)   # bpp leading zeros: the 'left' of the first pixel
    up = [0] * bpp + prior.tolist()
    for i, value in enumerate(line.tolist()):
        a, b = cur[i], up[i + bpp]
        if kind == 3:
            pred = (a + b) >> 1
        else:
            c = up[i]
            p = a + b - c
            pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
            pred = a if pa <= pb and pa <= pc else (b if pb <= pc else c)
        cur[i + bpp] = (value + pred) & 0xFF
    return np.asarray(cur[bpp:], dtype=np.uint8)


def read_png(path: str | Path) -> tuple[np.ndarray, str]:
    """(H, W, C) array and its sensor_msgs/Image encoding of a non-interlaced PNG (8 or 16 bits,
    grey, RGB, palette; alpha dropped). numpy + zlib only: no image library needed."""
    data = Path(path).read_bytes()
    if data[:8] != PNG_SIGNATURE:
        raise ValueError(f"{path}: not a PNG file")
    pos, chunks, palette, header = 8, [], None, None
    while pos + 8 <= len(data):
        length, kind = struct.unpack(">I4s", data[pos:pos + 8])
        body = data[pos + 8:pos + 8 + length]
        pos += 12 + length
        if kind == b"IHDR":
            header = struct.unpack(">IIBBBBB", body)
        elif kind == b"PLTE":
            palette = np.frombuffer(body, np.uint8).reshape(-1, 3)
        elif kind == b"IDAT":
            chunks.append(body)
        elif kind == b"IEND":
            break
    if header is None:
        raise ValueError(f"{path}: PNG without an IHDR chunk")
    width, height, depth, colour, _, _, interlace = header
    channels = {0: 1, 2: 3, 3: 1, 4: 2, 6: 4}.get(colour)
    if channels is None or interlace or depth not in (8, 16) or (colour == 3 and depth != 8):
        raise ValueError(f"{path}: unsupported PNG (colour type {colour}, {depth} bits, interlace {interlace}); "
                         "8- or 16-bit non-interlaced grey, RGB or palette images are read")
    bpp = channels * depth // 8
    stride = width * bpp
    raw = np.frombuffer(zlib.decompress(b"".join(chunks)), np.uint8)
    if raw.size != height * (stride + 1):
        raise ValueError(f"{path}: PNG data has {raw.size} bytes, expected {height * (stride + 1)}")
    raw = raw.reshape(height, stride + 1)
    rows = np.empty((height, stride), np.uint8)
    prior = np.zeros(stride, np.uint8)
    for y in range(height):
        prior = rows[y] = _unfilter_row(int(raw[y, 0]), raw[y, 1:], prior, bpp)
    if depth == 16:
        pixels = rows.view(">u2").astype(np.uint16).reshape(height, width, channels)
    else:
        pixels = rows.reshape(height, width, channels)
    if colour == 3:
        if palette is None:
            raise ValueError(f"{path}: palette PNG without a PLTE chunk")
        pixels, channels = palette[pixels[:, :, 0]], 3
    elif colour in (4, 6):
        pixels, channels = pixels[:, :, :-1], channels - 1
    encoding = {(1, 8): "mono8", (3, 8): "rgb8", (1, 16): "mono16", (3, 16): "rgb16"}[(channels, depth)]
    return np.ascontiguousarray(pixels), encoding


def read_kitti_calib(path: str | Path) -> dict[str, np.ndarray]:
    """P2 (3x4), R0_rect (3x3) and Tr_velo_to_cam (4x4) of a KITTI object calib file."""
    values: dict[str, np.ndarray] = {}
    for line in Path(path).read_text().splitlines():
        key, sep, rest = line.partition(":")
        if sep and rest.strip():
            values[key.strip()] = np.array([float(v) for v in rest.split()])
    aliases = {"P2": ("P2",), "R0_rect": ("R0_rect", "R_rect"), "Tr_velo_to_cam": ("Tr_velo_to_cam", "Tr_velo_cam")}
    found = {}
    for name, keys in aliases.items():
        key = next((k for k in keys if k in values), None)
        if key is None:
            raise ValueError(f"{path}: no {name} line (KITTI object calib: P2, R0_rect, Tr_velo_to_cam)")
        found[name] = values[key]
    sizes = {"P2": 12, "R0_rect": 9, "Tr_velo_to_cam": 12}
    for name, size in sizes.items():
        if found[name].size != size:
            raise ValueError(f"{path}: {name} has {found[name].size} numbers, expected {size}")
    velo_to_cam = np.eye(4)
    velo_to_cam[:3, :] = found["Tr_velo_to_cam"].reshape(3, 4)
    return {"P2": found["P2"].reshape(3, 4), "R0_rect": found["R0_rect"].reshape(3, 3),
            "Tr_velo_to_cam": velo_to_cam}


def camera_in_lidar(velo_to_cam: np.ndarray) -> np.ndarray:
    """T_lidar_camera (the /tf_static transform) from KITTI's Tr_velo_to_cam: its rotation made
    exactly orthonormal (KITTI prints 7 digits), then the rigid inverse."""
    u, _, vt = np.linalg.svd(velo_to_cam[:3, :3])
    rotation = u @ vt
    out = np.eye(4)
    out[:3, :3] = rotation.T
    out[:3, 3] = -rotation.T @ velo_to_cam[:3, 3]
    return out


def image_msg(pixels: np.ndarray, encoding: str, stamp_ns: int, frame_id: str):
    height, width = pixels.shape[:2]
    little = pixels.astype(pixels.dtype.newbyteorder("<"), copy=False)
    return msg_class(IMAGE)(header=make_header(stamp_ns, frame_id), height=height, width=width, encoding=encoding,
                            is_bigendian=0, step=width * pixels.shape[2] * pixels.dtype.itemsize,
                            data=np.ascontiguousarray(little).view(np.uint8).reshape(-1))


def camera_info_msg(calib: dict[str, np.ndarray], width: int, height: int, stamp_ns: int, frame_id: str):
    roi = msg_class("sensor_msgs/msg/RegionOfInterest")(x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
    return msg_class(CAMERA_INFO)(
        header=make_header(stamp_ns, frame_id), height=height, width=width, distortion_model="plumb_bob",
        d=np.zeros(5), k=np.ascontiguousarray(calib["P2"][:, :3]).reshape(-1),
        r=np.ascontiguousarray(calib["R0_rect"]).reshape(-1), p=np.ascontiguousarray(calib["P2"]).reshape(-1),
        binning_x=0, binning_y=0, roi=roi)


def _camera_files(bin_files: list[Path], images_dir: Path, calib_dir: Path) -> list[tuple[Path, Path]]:
    pairs, missing = [], []
    for scan in bin_files:
        image, calib = images_dir / f"{scan.stem}.png", calib_dir / f"{scan.stem}.txt"
        missing += [str(p) for p in (image, calib) if not p.is_file()]
        pairs.append((image, calib))
    if missing:
        shown = ", ".join(missing[:3]) + (f" and {len(missing) - 3} more" if len(missing) > 3 else "")
        raise FileNotFoundError(f"no camera file for every scan (same stem as the .bin): missing {shown}")
    return pairs


def kitti_to_bag(bin_files: list[Path], out: Path, topic: str = KITTI_TOPIC, rate_hz: float = 10.0,
                 start_ns: int = 1_700_000_000_000_000_000, storage: str | None = None, *,
                 images_dir: Path | None = None, calib_dir: Path | None = None, camera: str = "front",
                 compression: str = "none") -> int:
    """Write each scan as one PointCloud2 (x, y, z, intensity float32) at ``rate_hz``; with
    ``images_dir`` and ``calib_dir`` also its Image, CameraInfo and the LiDAR->camera /tf_static."""
    if (images_dir is None) != (calib_dir is None):
        raise ValueError("images_dir and calib_dir go together (an image needs its calibration)")
    frame_id = topic.strip("/").split("/")[1] if topic.count("/") >= 3 else "lidar"
    cameras = _camera_files(bin_files, Path(images_dir), Path(calib_dir)) if images_dir is not None else None
    camera_frame = optical_frame(camera)
    last_tf = None
    with BagWriter(out, storage=storage, compression=compression) as writer:
        for index, path in enumerate(bin_files):
            scan = np.fromfile(path, dtype=np.float32).reshape(-1, 4)
            points = structured(x=scan[:, 0], y=scan[:, 1], z=scan[:, 2], intensity=scan[:, 3])
            stamp = start_ns + int(index * 1e9 / rate_hz)
            if cameras is not None:
                calib = read_kitti_calib(cameras[index][1])
                transform = camera_in_lidar(calib["Tr_velo_to_cam"])
                if last_tf is None or not np.allclose(transform, last_tf, rtol=0.0, atol=1e-12):
                    writer.write("/tf_static", TF_MESSAGE, stamp,
                                 tf_message([(frame_id, camera_frame, stamp, transform)]))
                    last_tf = transform
            writer.write(topic, "sensor_msgs/msg/PointCloud2", stamp, make_pointcloud2(points, stamp, frame_id))
            if cameras is not None:
                pixels, encoding = read_png(cameras[index][0])
                writer.write(image_topic(camera), IMAGE, stamp, image_msg(pixels, encoding, stamp, camera_frame))
                writer.write(info_topic(camera), CAMERA_INFO, stamp,
                             camera_info_msg(calib, pixels.shape[1], pixels.shape[0], stamp, camera_frame))
    return len(bin_files)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="salt convert-kitti", description=__doc__.splitlines()[0], epilog=(
        "With --images and --calib each scan also gets /camera/NAME/image_raw (sensor_msgs/Image), "
        "/camera/NAME/camera_info (K = P2[:, :3], R = R0_rect, P = P2, D = 0, plumb_bob), both in frame "
        "camera_NAME_optical at the scan's stamp, and /tf_static with parent = the LiDAR frame, child = "
        "camera_NAME_optical, transform = inverse(Tr_velo_to_cam) (the camera's pose in the LiDAR frame); "
        "a point X projects as P2 * R0_rect * Tr_velo_to_cam * X."))
    parser.add_argument("velodyne_dir", type=Path, help="folder of NNNNNN.bin scans")
    parser.add_argument("--out", type=Path, required=True, help="bag to write (.mcap, .db3 or a folder)")
    parser.add_argument("--topic", default=KITTI_TOPIC)
    parser.add_argument("--rate-hz", type=float, default=10.0)
    parser.add_argument("--images", type=Path, default=None,
                        help="folder of NNNNNN.png camera images, one per scan (KITTI image_2); needs --calib")
    parser.add_argument("--calib", type=Path, default=None,
                        help="folder of NNNNNN.txt KITTI object calibrations (P2, R0_rect, Tr_velo_to_cam), "
                             "one per scan; needs --images")
    parser.add_argument("--camera", default="front",
                        help="camera name: topics /camera/NAME/image_raw and /camera/NAME/camera_info, "
                             "frame camera_NAME_optical (default front)")
    parser.add_argument("--compression", choices=("none", "zstd"), default="none",
                        help="MCAP chunk compression (default none)")
    args = parser.parse_args(argv)
    files = sorted(args.velodyne_dir.glob("*.bin"))
    if not files:
        parser.error(f"no .bin scans in {args.velodyne_dir}")
    if (args.images is None) != (args.calib is None):
        parser.error("--images and --calib go together (each image needs its calibration)")
    if not args.camera or "/" in args.camera or args.camera != args.camera.strip():
        parser.error(f"--camera {args.camera!r}: a plain name, e.g. front")
    try:
        n = kitti_to_bag(files, args.out, args.topic, args.rate_hz, images_dir=args.images, calib_dir=args.calib,
                         camera=args.camera, compression=args.compression)
    except (FileNotFoundError, ValueError) as error:
        parser.error(str(error))
    camera = f" with their {args.camera} camera images" if args.images is not None else ""
    print(f"wrote {n} scans{camera} to {args.out}")
    return 0
