"""The affordance model (torch only): text encoders, PointNet++ backbones, heads, distillation."""
