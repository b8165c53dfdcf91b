"""SGLATrack networks: one-stream ViT backbones with the similarity-guided selection module, centre head."""
from tracker.models.variants import VARIANTS, VariantConfig, get_variant
from tracker.models.sglatrack import SGLATrack, build_sglatrack, INFERENCE_MODES

__all__ = ["VARIANTS", "VariantConfig", "get_variant", "SGLATrack", "build_sglatrack", "INFERENCE_MODES"]
