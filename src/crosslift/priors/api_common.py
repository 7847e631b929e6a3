"""Shared machinery of the image-API priors (``gemini``, ``openai``).

CrossLift appendix ("Prompts Used for 2D the Generative Models"): models without a depth ControlNet
are given the untextured render, the depth map and the normal map of a view together with
:data:`crosslift.priors.prompts.API_PROMPT`, and answer with an image of the same view covered by a
wireframe quad mesh. :class:`ImageAPIPrior` holds what the providers share:

* the API key from the provider's usual environment variable (or the ``api_key`` option); a
  missing key is a :class:`~crosslift.errors.DependencyError` naming the variable;
* the base URL from the ``base_url`` option or an environment variable, so that tests (or a
  proxy) can point the official client at another address;
* a timeout per request, and ``retries`` further tries with exponential backoff
  (``backoff * 2**k`` seconds, at most 30) on HTTP 408/429/5xx and on connection errors or timeouts;
  the clients' own retries are switched off so that this is the only retry loop;
* a refused request is one line naming the provider and the HTTP status: 401/403 as a
  :class:`~crosslift.errors.DependencyError` (check the key), other 4xx as an
  :class:`~crosslift.errors.InputError`;
* aspect ratios: a provider offers a few output shapes, so the inputs are padded (with their own
  corner colour, the background) to the nearest offered aspect ratio and the padding is cut from
  the answer again;
* answers of another size: an answer whose aspect ratio is the one asked for is resized to the
  view's size (the providers choose their own pixel size); one within 5 % of it is resized with a
  warning (slight distortion); anything further off is an :class:`~crosslift.errors.ImageError`,
  because such an image cannot be aligned with the view's camera;
* ``samples`` requests per view, each its own guidance image, and the cache of
  :mod:`crosslift.priors.cache` (a re-run with the same record sends no request).
"""

from __future__ import annotations

import importlib
import io
import math
import os
import time
import warnings

import numpy as np
from PIL import Image, UnidentifiedImageError

from crosslift.errors import (
    CrossLiftWarning,
    DependencyError,
    ImageError,
    InputError,
    require,
)
from crosslift.priors.base import Guidance
from crosslift.priors.cache import GeneratedPrior, view_entries
from crosslift.priors.prompts import API_PROMPT
from crosslift.views.render import ViewInputs

__all__ = ["ImageAPIPrior", "RequestFailure", "transport_errors", "pad_to_aspect", "fit_answer",
           "encode_png", "decode_image"]

_TRANSIENT = (408, 429)
_MAX_DELAY = 30.0
# relative aspect-ratio error of an answer: below ASPECT_EXACT resized silently, below ASPECT_CLOSE
# resized with a warning, beyond it refused
ASPECT_EXACT = 0.01
ASPECT_CLOSE = 0.05


class RequestFailure(Exception):
    """A provider call failed: ``status`` (HTTP status or None for a transport error), ``message``."""

    def __init__(self, status: int | None, message: str):
        super().__init__(message)
        self.status = status
        self.message = message

    @property
    def transient(self) -> bool:
        return self.status is None or self.status in _TRANSIENT or self.status >= 500


def transport_errors() -> tuple[type, ...]:
    """Exception classes of a failed connection or timeout in the HTTP libraries the clients use."""

    found: list[type] = [ConnectionError, TimeoutError]
    for mod in ("httpx", "httpx2"):
        try:
            found.append(importlib.import_module(mod).TransportError)
        except (ImportError, AttributeError):
            pass
    return tuple(found)


def encode_png(image: np.ndarray) -> bytes:
    """PNG bytes of an (H, W) or (H, W, 3) uint8 image."""

    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(image, dtype=np.uint8)).save(buf, format="PNG")
    return buf.getvalue()


def decode_image(data: bytes, provider: str) -> np.ndarray:
    """(h, w, 3) uint8 RGB from encoded image bytes; an :class:`ImageError` if unreadable."""

    try:
        with Image.open(io.BytesIO(data)) as im:
            return np.asarray(im.convert("RGB"))
    except (UnidentifiedImageError, OSError, ValueError) as exc:
        raise ImageError(f"{provider} answered with data that is not a readable image ({exc})") from exc


def _rgb(img: np.ndarray) -> np.ndarray:
    a = np.asarray(img, dtype=np.uint8)
    return np.repeat(a[:, :, None], 3, axis=2) if a.ndim == 2 else a[:, :, :3]


def pad_to_aspect(image: np.ndarray, ratio: float) -> tuple[np.ndarray, tuple[int, int, int, int]]:
    """Pad ``image`` (centred, with its corner colour) to width / height = ``ratio``.

    Parameters
    ----------
    image : (H, W[, C]) uint8
    ratio : float
        Target width / height.

    Returns
    -------
    padded : (H', W'[, C]) uint8
    box : (top, left, H, W)
        Where the original lies in ``padded``.
    """
    img = np.asarray(image)
    H, W = img.shape[:2]
    if W / H < ratio:
        Hp, Wp = H, max(W, int(round(H * ratio)))
    else:
        Hp, Wp = max(H, int(round(W / ratio))), W
    top, left = (Hp - H) // 2, (Wp - W) // 2
    if (Hp, Wp) == (H, W):
        return img, (0, 0, H, W)
    out = np.empty((Hp, Wp) + img.shape[2:], dtype=img.dtype)
    out[...] = img[0, 0]  # the corner is background in every conditioning image
    out[top:top + H, left:left + W] = img
    return out, (top, left, H, W)


def fit_answer(answer: np.ndarray, shape: tuple[int, int], provider: str) -> np.ndarray:
    """Resize an answer to ``shape`` (H, W), checking its aspect ratio (see the module docstring).

    Raises
    ------
    ImageError
        The answer's aspect ratio differs from the view's by more than 5 %.
    """

    H, W = int(shape[0]), int(shape[1])
    ah, aw = answer.shape[:2]
    err = abs((aw / ah) / (W / H) - 1.0)
    if err > ASPECT_CLOSE:
        raise ImageError(f"{provider} answered with a {aw}x{ah} image for a {W}x{H} request: another "
                         "aspect ratio, so it cannot be aligned with the view")
    if err > ASPECT_EXACT:
        warnings.warn(f"{provider} answered with a {aw}x{ah} image for a {W}x{H} request; resized "
                      f"(aspect ratio off by {100 * err:.1f} %)", CrossLiftWarning, stacklevel=3)
    if (ah, aw) == (H, W):
        return answer
    # area-averaging when shrinking keeps thin grid lines; bicubic when enlarging
    method = Image.BOX if ah >= H else Image.BICUBIC
    return np.asarray(Image.fromarray(answer).resize((W, H), method))


class ImageAPIPrior(GeneratedPrior):
    """Base of the image-API priors; see the module docstring.

    Parameters
    ----------
    model : str, optional
        The provider's model id.
    prompt : str, optional
        Default: the paper's prompt for these models (:data:`~crosslift.priors.prompts.API_PROMPT`).
    api_key : str, optional
        Default: from the environment (never written to the record).
    base_url : str, optional
        Default: from the environment variable named by the subclass, else the provider's.
    timeout : float
        Seconds per request (image generation is slow: default 300).
    retries : int
        Further tries after a transient failure (default 4).
    backoff : float
        First retry delay in seconds, doubled each try (default 2).
    samples : int
        Requests (images) per view.
    seed : int
        Seed sent where the provider takes one: view ``i``, sample ``k`` gets ``seed + i + 1000 k``.
    """

    provider = "API"
    extra = ""
    client_module = ""
    default_model = ""
    key_envs: tuple[str, ...] = ()
    base_url_envs: tuple[str, ...] = ()
    #: aspect-ratio label -> width / height, the shapes the provider can answer with
    aspect_ratios: dict[str, float] = {"1:1": 1.0}
    takes_seed = False

    _OPTIONS = ("model", "prompt", "api_key", "base_url", "timeout", "retries", "backoff", "samples",
                "seed")

    def __init__(self, **options):

        allowed = self._OPTIONS + self._extra_options()
        unknown = sorted(set(options) - set(allowed))
        if unknown:
            raise InputError(f"prior '{self.name}' has no option {', '.join(unknown)}; "
                             f"its options are: {', '.join(allowed)}")
        o = dict(model=self.default_model, prompt=API_PROMPT, api_key=None, base_url=None,
                 timeout=300.0, retries=4, backoff=2.0, samples=1, seed=0)
        o.update(self._extra_defaults())
        o.update({k: v for k, v in options.items() if v is not None})
        for key, kind, lo in (("timeout", float, 1e-3), ("retries", int, 0), ("backoff", float, 0.0),
                              ("samples", int, 1), ("seed", int, None)):
            try:
                o[key] = kind(o[key])
            except (TypeError, ValueError):
                raise InputError(f"prior option {key} must be a number, got {o[key]!r}") from None
            if lo is not None and o[key] < lo:
                raise InputError(f"prior option {key} must be at least {lo}, got {o[key]!r}")
        if not isinstance(o["prompt"], str) or not o["prompt"].strip():
            raise InputError("prior option prompt must be a non-empty text")
        self.options = o
        self._client = None
        require(self.client_module, self.extra, f"the '{self.name}' prior")

    def _extra_defaults(self) -> dict:
        return {}

    # --- configuration ---------------------------------------------------------------------------
    def api_key(self) -> str:
        """The key from the ``api_key`` option or the environment; a DependencyError if none."""
        if self.options["api_key"]:
            return str(self.options["api_key"])
        for env in self.key_envs:
            if os.environ.get(env):
                return os.environ[env]
        names = " or ".join(self.key_envs)
        raise DependencyError(f"the '{self.name}' prior needs an API key for {self.provider}: set {names} "
                              "in the environment")

    def base_url(self) -> str | None:
        """The ``base_url`` option, else the first of :attr:`base_url_envs` that is set, else None."""
        if self.options["base_url"]:
            return str(self.options["base_url"])
        for env in self.base_url_envs:
            if os.environ.get(env):
                return os.environ[env]
        return None

    def client(self):
        """The provider's client (built on first use and kept)."""
        if self._client is None:
            self._client = self._make_client(self.api_key(), self.base_url(), self.options["timeout"])
        return self._client

    def choose_aspect(self, shape) -> str:
        """The offered aspect ratio nearest (in log scale) to that of ``shape`` (H, W)."""
        r = shape[1] / shape[0]
        return min(self.aspect_ratios, key=lambda k: abs(math.log(self.aspect_ratios[k] / r)))

    # --- to be implemented by a provider -----------------------------------------------------------
    def _make_client(self, api_key: str, base_url: str | None, timeout: float):  # pragma: no cover
        raise NotImplementedError

    def _request(self, client, images: list[bytes], prompt: str, aspect: str, seed: int | None) -> bytes:
        """One call; return the answer's encoded image, raise :class:`RequestFailure` on failure."""
        raise NotImplementedError  # pragma: no cover

    # --- requests ------------------------------------------------------------------------------------
    def call(self, images: list[np.ndarray], prompt: str, aspect: str, seed: int | None) -> np.ndarray:
        """Send ``images`` (padded to ``aspect``) and ``prompt``, with retries; the answer as RGB."""
        client = self.client()
        payload = [encode_png(im) for im in images]
        tries = int(self.options["retries"]) + 1
        for attempt in range(tries):
            try:
                data = self._request(client, payload, prompt, aspect, seed)
                return decode_image(data, self.provider)
            except RequestFailure as fail:
                if fail.status in (401, 403):
                    env = " or ".join(self.key_envs)
                    raise DependencyError(f"{self.provider} refused the request: HTTP {fail.status} "
                                          f"({_short(fail.message)}); check the API key ({env})") from None
                if not fail.transient:
                    raise InputError(f"{self.provider} refused the request: HTTP {fail.status} "
                                     f"({_short(fail.message)})") from None
                if attempt + 1 == tries:
                    what = f"HTTP {fail.status}" if fail.status else "no connection"
                    times = "once" if tries == 1 else f"{tries} times"
                    raise DependencyError(f"{self.provider} failed {times} ({what}: "
                                          f"{_short(fail.message)}); try again later") from None
                time.sleep(min(_MAX_DELAY, self.options["backoff"] * 2.0 ** attempt))
        raise AssertionError("unreachable")  # pragma: no cover

    def _conditioning(self, v: ViewInputs) -> list[np.ndarray]:
        """The untextured render, depth map and normal map of a view, as RGB (the prompt's order)."""
        return [_rgb(v.render), _rgb(v.depth), _rgb(v.normal)]

    def _answer_for(self, images: list[np.ndarray], shape, seed: int | None) -> np.ndarray:
        """Pad ``images`` (all of size ``shape``) to an offered aspect, ask, fit and crop the answer."""
        aspect = self.choose_aspect(shape)
        padded = [pad_to_aspect(im, self.aspect_ratios[aspect]) for im in images]
        top, left, h, w = padded[0][1]
        answer = self.call([p for p, _ in padded], self.options["prompt"], aspect, seed)
        answer = fit_answer(answer, padded[0][0].shape[:2], self.provider)
        return np.ascontiguousarray(answer[top:top + h, left:left + w])

    def seed_for(self, view: int, sample: int) -> int | None:
        if not self.takes_seed:
            return None
        return int(self.options["seed"]) + int(view) + 1000 * int(sample)

    def record(self, views: list[ViewInputs]) -> dict:
        o = self.options
        samples = int(o["samples"])
        params = {"samples": samples}
        params.update({k: o[k] for k in self._extra_options()})
        return {"prior": self.name, "models": {"model": str(o["model"])}, "prompt": o["prompt"],
                "seeds": [[self.seed_for(i, k) for k in range(samples)] for i in range(len(views))],
                "parameters": params, "views": view_entries(views)}

    def check_view(self, v: ViewInputs) -> None:
        """Its ``render``, ``depth`` and ``normal`` images are sent: they must have one size."""
        shapes = {np.shape(v.depth)[:2], np.shape(v.normal)[:2], np.shape(v.render)[:2]}
        if len(shapes) != 1 or min(next(iter(shapes))) < 1:
            raise InputError(f"view '{v.name}': render, depth and normal images must have one size, "
                             f"got {sorted(shapes)}")

    def _generate(self, views: list[ViewInputs]) -> Guidance:
        images, index = [], []
        for i, v in enumerate(views):
            for k in range(int(self.options["samples"])):
                images.append(self._answer_for(self._conditioning(v), np.shape(v.depth)[:2],
                                               self.seed_for(i, k)))
                index.append(i)
        return Guidance(images=images, view=index)


def _short(text, n: int = 200) -> str:
    s = " ".join(str(text).split())
    return s if len(s) <= n else s[: n - 3] + "..."
