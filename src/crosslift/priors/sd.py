"""``sd``: Stable Diffusion 1.5 or SDXL with a depth ControlNet, for GPUs too small for Flux.

Same role as :mod:`crosslift.priors.flux` (CrossLift Sec. 3.1): the depth map of each view
conditions a depth ControlNet through diffusers' ``StableDiffusionControlNetPipeline`` or
``StableDiffusionXLControlNetPipeline``, with the paper's prompt by default.

Weights (never downloaded by CrossLift; ``pip install 'crosslift[diffusion]'`` for the code):

* SD 1.5 (default): ``stable-diffusion-v1-5/stable-diffusion-v1-5`` and the depth ControlNet
  ``lllyasviel/control_v11f1p_sd15_depth``; 512 px, 30 steps, guidance 7.5, conditioning 1.0.
* SDXL (``xl=True``): ``stabilityai/stable-diffusion-xl-base-1.0`` and
  ``diffusers/controlnet-depth-sdxl-1.0``; 1024 px, 30 steps, guidance 7.5, conditioning 0.5.

Either may be a local folder; download a hub id with ``hf download ID``. When ``model`` is a local
folder, ``xl`` is read from its ``model_index.json`` unless given. The safety checker of SD 1.5 is
not loaded (the images are wireframe renders, and it would cost memory).
"""

from __future__ import annotations

import json
import os

import numpy as np

from crosslift.priors.base import register_prior
from crosslift.priors.diffusion_common import DiffusionPrior

__all__ = ["StableDiffusionPrior", "SD15_MODEL", "SD15_CONTROLNET", "SDXL_MODEL", "SDXL_CONTROLNET"]

SD15_MODEL = "stable-diffusion-v1-5/stable-diffusion-v1-5"
SD15_CONTROLNET = "lllyasviel/control_v11f1p_sd15_depth"
SDXL_MODEL = "stabilityai/stable-diffusion-xl-base-1.0"
SDXL_CONTROLNET = "diffusers/controlnet-depth-sdxl-1.0"

_SD15 = dict(model=SD15_MODEL, controlnet=SD15_CONTROLNET, steps=30, guidance_scale=7.5,
             conditioning_scale=1.0, resolution=512)
_SDXL = dict(model=SDXL_MODEL, controlnet=SDXL_CONTROLNET, steps=30, guidance_scale=7.5,
             conditioning_scale=0.5, resolution=1024)


def _is_xl_folder(path) -> bool | None:
    """``True``/``False`` from a local diffusers folder's ``model_index.json``; ``None`` if unknown."""
    try:
        with open(os.path.join(os.path.expanduser(os.fspath(path)), "model_index.json"),
                  encoding="utf-8") as fh:
            return "XL" in str(json.load(fh).get("_class_name", ""))
    except (OSError, ValueError, AttributeError):
        return None


@register_prior("sd")
class StableDiffusionPrior(DiffusionPrior):
    """SD 1.5 / SDXL + depth ControlNet; options as
    :class:`~crosslift.priors.diffusion_common.DiffusionPrior` plus ``xl`` (bool: SDXL) and
    ``negative_prompt``."""

    label = "Stable Diffusion"

    def __init__(self, **options):
        xl = options.get("xl")
        if xl is None:
            pipe = options.get("pipeline")
            if pipe is not None:
                xl = "XL" in type(pipe).__name__
            elif options.get("model") is not None:
                xl = bool(_is_xl_folder(options["model"]))
            else:
                xl = False
        if isinstance(xl, str):
            xl = xl.strip().lower() in ("1", "true", "yes", "on")
        self.xl = bool(xl)
        self.label = "SDXL" if self.xl else "SD 1.5"
        self.defaults = dict(_SDXL if self.xl else _SD15, negative_prompt="")
        self.default_model = self.defaults.pop("model")
        self.default_controlnet = self.defaults.pop("controlnet")
        super().__init__(**{k: v for k, v in options.items() if k != "xl"})
        self.options["xl"] = self.xl

    @classmethod
    def _extra_options(cls) -> tuple[str, ...]:
        return ("negative_prompt", "xl")

    def _load(self, dtype):
        import diffusers

        o = self.options
        kind = self.label
        controlnet = self._from_pretrained(diffusers.ControlNetModel, o["controlnet"],
                                           self._controlnet_label(), "controlnet",
                                           torch_dtype=dtype)
        if self.xl:
            return self._from_pretrained(diffusers.StableDiffusionXLControlNetPipeline, o["model"],
                                         f"{kind} base model", "model", controlnet=controlnet,
                                         torch_dtype=dtype)
        return self._from_pretrained(diffusers.StableDiffusionControlNetPipeline, o["model"],
                                     f"{kind} base model", "model", controlnet=controlnet,
                                     torch_dtype=dtype, safety_checker=None,
                                     requires_safety_checker=False)

    def _call(self, pipe, prompts, controls, generators, height, width):
        o = self.options
        neg = o.get("negative_prompt") or None
        out = pipe(prompt=prompts, image=controls,
                   negative_prompt=[neg] * len(prompts) if neg else None,
                   controlnet_conditioning_scale=o["conditioning_scale"],
                   num_inference_steps=o["steps"], guidance_scale=o["guidance_scale"],
                   height=height, width=width, generator=generators, output_type="np")
        return np.asarray(out.images)
