"""Robot configs for real-arm experiments (SO-101, UR3e). Filled by a later issue."""
