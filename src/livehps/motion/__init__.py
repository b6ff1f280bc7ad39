"""Human motion as per-frame SMPL parameters: clips, importers, generation, augmentation."""

from livehps.motion.clip import MotionClip, MotionFileError, load_clip, save_clip

__all__ = ["MotionClip", "MotionFileError", "load_clip", "save_clip"]
