"""``flux``: Flux.1 with a depth ControlNet (the paper's main generator, CrossLift Sec. 3.1).

The depth map of each view (``ViewInputs.depth``, near bright) conditions a Flux depth ControlNet
through diffusers' ``FluxControlNetPipeline``; the prompt defaults to the paper's prompt
(:data:`crosslift.priors.prompts.FLUX_PROMPT`).

Weights (never downloaded by CrossLift; ``pip install 'crosslift[diffusion]'`` for the code):

* base model ``model``: default ``black-forest-labs/FLUX.1-dev`` (gated on the hub: accept its
  licence, ``hf auth login``, then ``hf download black-forest-labs/FLUX.1-dev``), or a local folder;
* depth ControlNet ``controlnet``: default ``Shakker-Labs/FLUX.1-dev-ControlNet-Depth`` (diffusers
  format, trained on Flux.1-dev; it encodes the depth map with the VAE). XLabs' diffusers port
  ``XLabs-AI/flux-controlnet-depth-diffusers`` (which reads the depth image through its own input
  block) works too. Either may be a local folder.

Defaults follow the Shakker-Labs model card: 28 steps, guidance 3.5, conditioning scale 0.5,
1024 px on the long side.

Example
-------
>>> from crosslift.priors import get_prior                                   # doctest: +SKIP
>>> prior = get_prior("flux", samples=2, cpu_offload="model")                # doctest: +SKIP
>>> g = prior.guidance(views, out_dir="out")  # out/guidance/front_s0.png ...  # doctest: +SKIP
"""

from __future__ import annotations

import numpy as np

from crosslift.priors.base import register_prior
from crosslift.priors.diffusion_common import DiffusionPrior

__all__ = ["FluxPrior", "DEFAULT_MODEL", "DEFAULT_CONTROLNET"]

DEFAULT_MODEL = "black-forest-labs/FLUX.1-dev"
DEFAULT_CONTROLNET = "Shakker-Labs/FLUX.1-dev-ControlNet-Depth"


@register_prior("flux")
class FluxPrior(DiffusionPrior):
    """Flux.1 + depth ControlNet; options as :class:`~crosslift.priors.diffusion_common.DiffusionPrior`
    plus ``max_sequence_length`` (T5 tokens, default 512)."""

    label = "Flux"
    default_model = DEFAULT_MODEL
    default_controlnet = DEFAULT_CONTROLNET
    gated_models = (DEFAULT_MODEL,)
    defaults = dict(steps=28, guidance_scale=3.5, conditioning_scale=0.5, resolution=1024,
                    max_sequence_length=512)

    @classmethod
    def _extra_options(cls) -> tuple[str, ...]:
        return ("max_sequence_length",)

    def _load(self, dtype):
        from diffusers import FluxControlNetModel, FluxControlNetPipeline

        o = self.options
        controlnet = self._from_pretrained(FluxControlNetModel, o["controlnet"],
                                           self._controlnet_label(), "controlnet", torch_dtype=dtype)
        return self._from_pretrained(FluxControlNetPipeline, o["model"], f"{self.label} base model", "model",
                                     controlnet=controlnet, torch_dtype=dtype)

    def _latent_multiple(self, pipe) -> int:
        # Flux packs 2x2 latent patches: sizes must be multiples of twice the VAE factor
        return 2 * int(getattr(pipe, "vae_scale_factor", 8))

    def _call(self, pipe, prompts, controls, generators, height, width):
        o = self.options
        out = pipe(prompt=prompts, control_image=controls,
                   controlnet_conditioning_scale=o["conditioning_scale"],
                   num_inference_steps=o["steps"], guidance_scale=o["guidance_scale"],
                   height=height, width=width, generator=generators, output_type="np",
                   max_sequence_length=o["max_sequence_length"])
        return np.asarray(out.images)
