"""Format code, on the well-kept libraries and without ROS: CDR messages (``cdr``), ros2msg
schemas (``msgdefs``, from rosbags' type store), rosbag2 MCAP bags (``bag``: writing through
``mcap.writer.Writer``, reading through the ``mcap`` library's record readers with the
damage located and read past) and ``metadata.yaml``."""
