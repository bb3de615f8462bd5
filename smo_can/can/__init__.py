"""CAN layer: DBC signal mapping, E2E checks, frame codecs and the tick (no bus, no loop)."""
