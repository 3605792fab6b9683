"""The pure arena core: numpy only, no ROS imports (docs/arena-spec.md)."""
