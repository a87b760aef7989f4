"""The overhead camera tracker node: camera frames in, tracked poses and every robot's sensing out."""
