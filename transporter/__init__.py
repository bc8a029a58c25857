"""The 3D Implicit Transporter: self-supervised, temporally consistent 3D keypoints from point-cloud pairs."""
