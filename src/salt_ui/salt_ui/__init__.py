"""salt ui: browser refinement of a SALT presegmentation into SemanticKITTI labels (no rclpy)."""
