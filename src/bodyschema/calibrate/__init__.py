"""Kinematic self-calibration from self-touch (see :mod:`.fit`)."""
