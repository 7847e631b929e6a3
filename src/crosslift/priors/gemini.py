"""``gemini``: Google Gemini image generation as the guidance generator (CrossLift appendix).

Each view's untextured render, depth map and normal map are sent with the paper's prompt
(:data:`~crosslift.priors.prompts.API_PROMPT`) through the official ``google-genai`` client
(``pip install 'crosslift[gemini]'``); the answer's image is the guidance image of that view.

With ``grid=True`` the six canonical views are sent at once as three 3x2 grids (renders, depth
maps, normal maps; rows Left, Front / Right, Back / Top, Bottom, see
:func:`crosslift.views.grid.compose_grid`) with the paper's grid prompt
(:data:`~crosslift.priors.prompts.GRID_PROMPT`), for better multi-view consistency; the answer is
split back into the six views (:func:`crosslift.views.grid.split_grid`).

Configuration: the key from ``GEMINI_API_KEY`` (or ``GOOGLE_API_KEY``); the endpoint from the
``base_url`` option, ``CROSSLIFT_GEMINI_BASE_URL`` or ``GOOGLE_GEMINI_BASE_URL`` (default: Google's).
The model defaults to ``gemini-3-pro-image-preview`` (the image model of the Gemini 3 Pro family
the paper used); any Gemini model that answers with images works (``model=``). Sizes, retries and
errors: :mod:`crosslift.priors.api_common`.
"""

from __future__ import annotations

import numpy as np

from crosslift.errors import ImageError, InputError
from crosslift.priors.api_common import ImageAPIPrior, RequestFailure, transport_errors
from crosslift.priors.base import Guidance, register_prior
from crosslift.priors.prompts import GRID_PROMPT
from crosslift.views.cameras import CANONICAL_NAMES
from crosslift.views.grid import compose_grid, split_grid
from crosslift.views.render import ViewInputs

__all__ = ["GeminiPrior", "DEFAULT_MODEL"]

DEFAULT_MODEL = "gemini-3-pro-image-preview"


@register_prior("gemini")
class GeminiPrior(ImageAPIPrior):
    """Gemini; options as :class:`~crosslift.priors.api_common.ImageAPIPrior` plus ``grid``
    (bool: the six canonical views in one 3x2 grid request)."""

    provider = "Gemini"
    extra = "gemini"
    client_module = "google.genai"
    default_model = DEFAULT_MODEL
    key_envs = ("GEMINI_API_KEY", "GOOGLE_API_KEY")
    base_url_envs = ("CROSSLIFT_GEMINI_BASE_URL", "GOOGLE_GEMINI_BASE_URL")
    # the aspect ratios Gemini's image models can answer with
    aspect_ratios = {"1:1": 1.0, "2:3": 2 / 3, "3:2": 3 / 2, "3:4": 3 / 4, "4:3": 4 / 3, "4:5": 4 / 5,
                     "5:4": 5 / 4, "9:16": 9 / 16, "16:9": 16 / 9, "21:9": 21 / 9}
    takes_seed = True

    def __init__(self, **options):
        grid = options.get("grid")
        if isinstance(grid, str):
            grid = grid.strip().lower() in ("1", "true", "yes", "on")
        options["grid"] = bool(grid)
        if options["grid"] and options.get("prompt") is None:

            options["prompt"] = GRID_PROMPT
        super().__init__(**options)

    @classmethod
    def _extra_options(cls) -> tuple[str, ...]:
        return ("grid",)

    def _extra_defaults(self) -> dict:
        return {"grid": False}

    def _make_client(self, api_key, base_url, timeout):
        from google import genai
        from google.genai import types

        # no retry_options: the retry loop of ImageAPIPrior.call is the only one
        http = types.HttpOptions(base_url=base_url, timeout=int(round(timeout * 1000)))
        return genai.Client(api_key=api_key, vertexai=False, http_options=http)

    def _request(self, client, images, prompt, aspect, seed):
        from google.genai import errors, types

        parts = [types.Part.from_bytes(data=b, mime_type="image/png") for b in images]
        parts.append(types.Part.from_text(text=prompt))
        config = types.GenerateContentConfig(response_modalities=["TEXT", "IMAGE"], seed=seed,
                                             image_config=types.ImageConfig(aspect_ratio=aspect))
        try:
            resp = client.models.generate_content(model=self.options["model"],
                                                  contents=[types.Content(role="user", parts=parts)],
                                                  config=config)
        except errors.APIError as exc:
            raise RequestFailure(exc.code, exc.message or str(exc)) from exc
        except transport_errors() as exc:
            raise RequestFailure(None, f"{type(exc).__name__}: {exc}") from exc
        texts = []
        for cand in resp.candidates or []:
            for part in (cand.content.parts if cand.content else None) or []:
                if part.inline_data is not None and part.inline_data.data:
                    return part.inline_data.data
                if part.text:
                    texts.append(part.text)
        said = " ".join(" ".join(texts).split())[:160]
        raise ImageError(f"Gemini answered without an image{': ' + said if said else ''}; try again or "
                         "another model")

    # --- grid mode ---------------------------------------------------------------------------------
    def record(self, views):
        rec = super().record(views)
        if self.options["grid"]:
            # one request per sample for all six views: they share its seed
            rec["seeds"] = [[self.seed_for(0, k) for k in range(int(self.options["samples"]))]
                            for _ in views]
        return rec

    def _generate(self, views: list[ViewInputs]) -> Guidance:
        if not self.options["grid"]:
            return super()._generate(views)

        names = [str(v.name) for v in views]
        if sorted(names) != sorted(CANONICAL_NAMES):
            raise InputError(f"the gemini grid mode needs exactly the 6 canonical views "
                             f"({', '.join(CANONICAL_NAMES)}), got {', '.join(names)}; render 6 views "
                             "or use grid=false")
        cond = {n: self._conditioning(v) for n, v in zip(names, views)}
        grids = [compose_grid({n: c[j] for n, c in cond.items()}) for j in range(3)]
        H, W = np.shape(views[0].depth)[:2]
        per_view: dict[int, list] = {i: [] for i in range(len(views))}
        for k in range(int(self.options["samples"])):
            answer = self._answer_for(grids, grids[0].shape[:2], self.seed_for(0, k))
            cells = split_grid(answer, (H, W))
            for i, n in enumerate(names):
                per_view[i].append(np.ascontiguousarray(cells[n]))
        images = [im for i in range(len(views)) for im in per_view[i]]
        index = [i for i in range(len(views)) for _ in per_view[i]]
        return Guidance(images=images, view=index)
