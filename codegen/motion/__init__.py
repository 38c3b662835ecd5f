"""Where the feet go and the joint and motor angles that take them there."""
