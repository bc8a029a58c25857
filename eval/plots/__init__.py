"""Figures of Transporter keypoints and training curves."""
