"""Test and demo harness: the daemon on a fake clock or a virtual bus, its captures scored."""
