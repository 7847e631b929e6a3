"""``openai``: OpenAI image editing as the guidance generator (CrossLift appendix).

Each view's untextured render, depth map and normal map are sent as the input images of the
images edit endpoint (``/v1/images/edits``) with the paper's prompt
(:data:`~crosslift.priors.prompts.API_PROMPT`) through the official ``openai`` client
(``pip install 'crosslift[openai]'``); the answer (``b64_json``) is the view's guidance image.

Configuration: the key from ``OPENAI_API_KEY``; the endpoint from the ``base_url`` option,
``CROSSLIFT_OPENAI_BASE_URL`` or ``OPENAI_BASE_URL`` (default: OpenAI's; it ends in ``/v1``).
The model defaults to ``gpt-image-1``; ``quality`` (low, medium, high, auto) is passed on when
given. The endpoint answers 1024x1024, 1536x1024 or 1024x1536 images: the inputs are padded to
the nearest of these shapes and the padding is cut from the answer. Retries and errors:
:mod:`crosslift.priors.api_common`.
"""

from __future__ import annotations

import base64
import binascii

from crosslift.errors import ImageError, InputError
from crosslift.priors.api_common import ImageAPIPrior, RequestFailure
from crosslift.priors.base import register_prior

__all__ = ["OpenAIPrior", "DEFAULT_MODEL"]

DEFAULT_MODEL = "gpt-image-1"
_INPUT_NAMES = ("render", "depth", "normal")


@register_prior("openai")
class OpenAIPrior(ImageAPIPrior):
    """OpenAI images edit; options as :class:`~crosslift.priors.api_common.ImageAPIPrior` plus
    ``quality``. OpenAI takes no seed: samples differ by the model's own randomness."""

    provider = "OpenAI"
    extra = "openai"
    client_module = "openai"
    default_model = DEFAULT_MODEL
    key_envs = ("OPENAI_API_KEY",)
    base_url_envs = ("CROSSLIFT_OPENAI_BASE_URL", "OPENAI_BASE_URL")
    aspect_ratios = {"1024x1024": 1.0, "1536x1024": 1.5, "1024x1536": 2 / 3}

    def __init__(self, **options):
        super().__init__(**options)
        q = self.options["quality"]
        if q is not None and q not in ("low", "medium", "high", "auto"):
            raise InputError(f"prior option quality must be low, medium, high or auto, got {q!r}")

    @classmethod
    def _extra_options(cls) -> tuple[str, ...]:
        return ("quality",)

    def _extra_defaults(self) -> dict:
        return {"quality": None}

    def _make_client(self, api_key, base_url, timeout):
        import openai

        # max_retries=0: the retry loop of ImageAPIPrior.call is the only one
        return openai.OpenAI(api_key=api_key, base_url=base_url, timeout=timeout, max_retries=0)

    def _request(self, client, images, prompt, aspect, seed):
        import openai

        files = [(f"{name}.png", data, "image/png") for name, data in zip(_INPUT_NAMES, images)]
        extra = {"quality": self.options["quality"]} if self.options["quality"] else {}
        try:
            resp = client.images.edit(model=self.options["model"], image=files, prompt=prompt,
                                      size=aspect, n=1, **extra)
        except openai.APIStatusError as exc:
            raise RequestFailure(exc.status_code, exc.message or str(exc)) from exc
        except openai.APIConnectionError as exc:
            raise RequestFailure(None, f"{type(exc).__name__}: {exc}") from exc
        data = resp.data[0] if resp.data else None
        if data is None or not data.b64_json:
            raise ImageError("OpenAI answered without image data (b64_json); use a gpt-image model")
        try:
            return base64.b64decode(data.b64_json, validate=True)
        except (binascii.Error, ValueError) as exc:
            raise ImageError("OpenAI answered with b64_json that is not valid base64") from exc
