"""Shared machinery of the depth-ControlNet diffusion priors (``flux``, ``sd``).

CrossLift Sec. 3.1: a ControlNet conditioned on the depth map ``D`` of each of the ``B`` views and on
the prompt ``y`` generates ``I`` (B, H, W, 3), images of the object covered by a wireframe quad mesh.
:class:`DiffusionPrior` holds what both model families share: option checking, where the weights
come from (a local folder or the local Hugging Face cache, never a download), device and dtype,
memory options, batching the views, one seed per image, ``samples`` images per view and the
cache of :mod:`crosslift.priors.cache`. A subclass names its defaults and implements
:meth:`DiffusionPrior._load` and :meth:`DiffusionPrior._call`.

The pipeline may be given already built (``pipeline=``): any object that is called like the
diffusers pipeline of the family. That is how tests swap in tiny pipelines built from configs.
"""

from __future__ import annotations

import os
import warnings

import numpy as np
from PIL import Image

from crosslift.errors import CrossLiftWarning, DependencyError, InputError, require
from crosslift.priors.base import Guidance
from crosslift.priors.cache import GeneratedPrior, view_entries
from crosslift.priors.prompts import FLUX_PROMPT
from crosslift.views.render import ViewInputs

__all__ = ["DiffusionPrior", "generation_size", "seed_for", "resolve_source"]

# seeds: view i, sample k -> seed + i + SAMPLE_STRIDE * k, so adding samples or views keeps the
# images generated before (sample 0 of view i always uses seed + i)
SAMPLE_STRIDE = 1000


def seed_for(seed: int, view: int, sample: int) -> int:
    """Seed of sample ``sample`` of view ``view``: ``seed + view + 1000 * sample``."""
    return int(seed) + int(view) + SAMPLE_STRIDE * int(sample)


def generation_size(shape: tuple[int, int], resolution: int, multiple: int) -> tuple[int, int]:
    """Size (h, w) at which to generate a view of size ``shape``.

    The long side becomes ``resolution``, the aspect ratio is kept, and both sides are rounded to
    a multiple of ``multiple`` (the latent grid of the model), at least one multiple.

    Parameters
    ----------
    shape : (H, W)
    resolution : int
    multiple : int

    Returns
    -------
    (h, w) : tuple of int
    """
    H, W = int(shape[0]), int(shape[1])
    s = float(resolution) / max(H, W)
    h = max(multiple, int(round(H * s / multiple)) * multiple)
    w = max(multiple, int(round(W * s / multiple)) * multiple)
    return h, w


def _looks_like_path(s: str) -> bool:
    return s.startswith(("/", "./", "../", "~")) or os.sep + os.sep in s or s.endswith(os.sep)


def resolve_source(source: str) -> tuple[str, bool]:
    """``(path_or_id, is_local)`` for a model given as a local folder or a Hugging Face hub id.

    Raises
    ------
    DependencyError
        ``source`` names a local folder that does not exist.
    """
    source = os.fspath(source)
    expanded = os.path.expanduser(source)
    if os.path.exists(expanded):
        return expanded, True
    if _looks_like_path(source):
        raise DependencyError(f"model folder '{source}' does not exist; give an existing local "
                              "folder or a Hugging Face model id that is in the local cache")
    return source, False


def _hub_cache() -> str:
    try:
        from huggingface_hub import constants

        return str(constants.HF_HUB_CACHE)
    except Exception:  # noqa: BLE001  # pragma: no cover - huggingface_hub comes with diffusers
        return "~/.cache/huggingface/hub"


def missing_model_error(what: str, source: str, option: str, exc: BaseException,
                        gated: bool = False, cache=None) -> DependencyError:
    """The one-line :class:`DependencyError` for weights that are not on this machine."""
    reason = str(exc).strip().splitlines()[0][:160] if str(exc).strip() else type(exc).__name__
    if os.path.isdir(os.path.expanduser(source)):
        return DependencyError(f"{what} in '{source}' could not be loaded ({reason}); the folder must "
                               "hold a diffusers model saved with save_pretrained")
    login = " (gated: accept its licence on the hub and run `hf auth login` first)" if gated else ""
    return DependencyError(
        f"{what} '{source}' is not in the local Hugging Face cache ({cache or _hub_cache()}) and "
        f"CrossLift never downloads weights: run `hf download {source}`{login} (older huggingface_hub: "
        f"`huggingface-cli download {source}`), or point --{option} (prior option {option}=PATH) at a "
        "local copy"
    )


class DiffusionPrior(GeneratedPrior):
    """Base of the depth-ControlNet priors; see the module docstring.

    Parameters
    ----------
    model : str, optional
        Base model: a local folder (diffusers layout) or a hub id found in the local cache.
    controlnet : str, optional
        Depth ControlNet: a local folder or a cached hub id.
    pipeline : object, optional
        An already built pipeline (used as is; ``model``/``controlnet`` are then only recorded).
    prompt : str, optional
        Default: the paper's prompt (:data:`crosslift.priors.prompts.FLUX_PROMPT`).
    negative_prompt : str, optional
        (``sd`` only) What the images should not show.
    steps : int, optional
        Denoising steps.
    guidance_scale : float, optional
        Classifier-free (SD) or distilled (Flux) guidance scale.
    conditioning_scale : float, optional
        ControlNet conditioning scale.
    resolution : int, optional
        Long side of the generated images (rounded to the model's latent grid); the images are
        resized back to each view's size.
    seed : int
        Image ``k`` of view ``i`` uses ``seed + i + 1000 k``.
    samples : int
        Images per view (``--samples K``); each enters the multi-view solve as its own constraints.
    batch_size : int
        Images per pipeline call.
    device : {"auto", "cuda", "cpu", ...}
        ``auto``: CUDA when available, else the CPU (with a warning: it is slow).
    dtype : {"auto", "bfloat16", "float16", "float32"}
        ``auto``: bfloat16 on CUDA (float16 where bfloat16 is unsupported), float32 on the CPU.
    cpu_offload : {"none", "model", "sequential"}
        Offload idle sub-models to the CPU (CUDA only): ``model`` saves much memory at little cost,
        ``sequential`` saves the most and is slow.
    vae_tiling : bool
        Decode the latents tile by tile (for large resolutions on small GPUs).
    cache_dir : str, optional
        Hugging Face hub cache to look in for hub ids (default: the usual one, ``HF_HUB_CACHE`` /
        ``HF_HOME``); never written to.
    max_sequence_length : int, optional
        (``flux`` only) Text tokens of the T5 encoder.
    """

    #: what the weights are called in messages, the defaults; set by subclasses
    label = "diffusion model"
    default_model = ""
    default_controlnet = ""
    gated_models: tuple[str, ...] = ()
    defaults: dict = {}
    extra = "diffusion"

    _OPTIONS = ("model", "controlnet", "pipeline", "prompt", "steps", "guidance_scale",
                "conditioning_scale", "resolution", "seed", "samples", "batch_size", "device",
                "dtype", "cpu_offload", "vae_tiling", "cache_dir")

    def __init__(self, **options):
        unknown = sorted(set(options) - set(self._OPTIONS) - set(self._extra_options()))
        if unknown:
            raise InputError(f"prior '{self.name}' has no option {', '.join(unknown)}; "
                             f"its options are: {', '.join(self._OPTIONS + self._extra_options())}")
        # None means "the default" so that a CLI can pass every option it has
        opts = dict(self._base_defaults())
        opts.update(self.defaults)
        opts.update({k: v for k, v in options.items() if v is not None})
        self.options = opts
        self._pipeline = opts.pop("pipeline", None)
        self._check_options()
        # fail early, before any rendering, when the extra or the weights are missing
        require("torch", self.extra, f"the '{self.name}' prior")
        require("diffusers", self.extra, f"the '{self.name}' prior")
        if self._pipeline is None:
            self.check_weights()

    def _base_defaults(self) -> dict:

        return dict(model=self.default_model, controlnet=self.default_controlnet, prompt=FLUX_PROMPT,
                    seed=0, samples=1, batch_size=1, device="auto",
                    dtype="auto", cpu_offload="none", vae_tiling=False, cache_dir=None)

    _INTS = ("steps", "resolution", "samples", "batch_size", "seed", "max_sequence_length")
    _FLOATS = ("guidance_scale", "conditioning_scale")

    def _check_options(self) -> None:
        """Check and coerce the options (the CLI may hand them over as text)."""
        o = self.options
        for key in self._INTS:
            if key in o:
                o[key] = _as_number(key, o[key], int, minimum=None if key == "seed" else 1)
        for key in self._FLOATS:
            if key in o:
                o[key] = _as_number(key, o[key], float, minimum=0.0)
        if isinstance(o["vae_tiling"], str):
            o["vae_tiling"] = o["vae_tiling"].strip().lower() in ("1", "true", "yes", "on")
        o["vae_tiling"] = bool(o["vae_tiling"])
        if o["cpu_offload"] not in ("none", "model", "sequential"):
            raise InputError(f"prior option cpu_offload must be none, model or sequential, "
                             f"got {o['cpu_offload']!r}")
        if o["dtype"] not in ("auto", "bfloat16", "float16", "float32"):
            raise InputError(f"prior option dtype must be auto, bfloat16, float16 or float32, "
                             f"got {o['dtype']!r}")
        if not isinstance(o["prompt"], str) or not o["prompt"].strip():
            raise InputError("prior option prompt must be a non-empty text")

    # --- device, dtype, loading ----------------------------------------------------------------
    def _device(self) -> str:
        import torch

        dev = str(self.options["device"])
        if dev == "auto":
            return "cuda" if torch.cuda.is_available() else "cpu"
        if dev.startswith("cuda") and not torch.cuda.is_available():
            raise DependencyError(f"device '{dev}' was asked for but torch sees no CUDA GPU; "
                                  "use device=cpu (slow) or install a CUDA build of torch")
        return dev

    def _dtype(self, device: str):
        import torch

        name = self.options["dtype"]
        if name == "auto":
            if device.startswith("cuda"):
                return torch.bfloat16 if torch.cuda.is_bf16_supported() else torch.float16
            return torch.float32
        return getattr(torch, name)

    def pipeline(self):
        """The pipeline: the one given, or loaded from local files on first use (then kept)."""
        if self._pipeline is not None:
            return self._pipeline
        device = self._device()
        dtype = self._dtype(device)
        if not device.startswith("cuda"):
            warnings.warn(f"the '{self.name}' prior runs on the CPU in {str(dtype).split('.')[-1]}: "
                          "expect minutes per image; a CUDA GPU is much faster", CrossLiftWarning,
                          stacklevel=2)
        pipe = self._load(dtype)
        self._place(pipe, device)
        self._pipeline = pipe
        return pipe

    def _place(self, pipe, device: str) -> None:
        """Move to the device, or set up CPU offload, and VAE tiling."""
        offload = self.options["cpu_offload"]
        if offload != "none" and device.startswith("cuda"):
            require("accelerate", self.extra, "CPU offload")
            if offload == "model":
                pipe.enable_model_cpu_offload(device=device)
            else:
                pipe.enable_sequential_cpu_offload(device=device)
        else:
            if offload != "none":
                warnings.warn(f"cpu_offload={offload} needs a CUDA GPU; ignored on {device}",
                              CrossLiftWarning, stacklevel=3)
            pipe.to(device)
        if self.options["vae_tiling"] and getattr(pipe, "vae", None) is not None:
            pipe.vae.enable_tiling()

    def check_weights(self) -> None:
        """Raise the missing-weights :class:`DependencyError` now if a model is not on this machine.

        A cheap look (a local folder exists; a hub id's ``model_index.json`` / ``config.json`` is in
        the local cache), so that a run fails before rendering rather than at the guidance stage.
        """
        from huggingface_hub import try_to_load_from_cache

        for option, what, marker in (("model", f"{self.label} base model", "model_index.json"),
                                     ("controlnet", f"{self._controlnet_label()}", "config.json")):
            source = str(self.options[option])
            path, local = resolve_source(source)
            if local:
                continue
            try:
                found = try_to_load_from_cache(path, marker, cache_dir=self.options["cache_dir"])
            except (ValueError, OSError) as exc:  # not a valid repo id either
                raise DependencyError(f"{what} '{source}' is neither a local folder nor a Hugging Face "
                                      f"model id ({exc})") from exc
            if not isinstance(found, str):
                raise missing_model_error(what, source, option, FileNotFoundError(marker),
                                          gated=source in self.gated_models,
                                          cache=self.options["cache_dir"])

    def _controlnet_label(self) -> str:
        return f"{self.label} depth ControlNet"

    def _from_pretrained(self, cls, source: str, what: str, option: str, **kwargs):
        """``cls.from_pretrained(source, local_files_only=True)`` with a clear error when missing."""
        path, _ = resolve_source(source)
        if "torch_dtype" in kwargs:
            kwargs.update(_dtype_kwarg(kwargs.pop("torch_dtype")))
        try:
            if self.options["cache_dir"]:
                kwargs["cache_dir"] = os.path.expanduser(str(self.options["cache_dir"]))
            return cls.from_pretrained(path, local_files_only=True, **kwargs)
        except (OSError, ValueError) as exc:
            raise missing_model_error(what, source, option, exc, gated=source in self.gated_models,
                                      cache=self.options["cache_dir"]) from exc

    def _load(self, dtype):  # pragma: no cover - abstract
        raise NotImplementedError

    def _call(self, pipe, prompts, controls, generators, height, width):  # pragma: no cover
        """Run the pipeline on a batch; return (b, height, width, 3) float images in [0, 1]."""
        raise NotImplementedError

    def _latent_multiple(self, pipe) -> int:
        return int(getattr(pipe, "vae_scale_factor", 8))

    # --- generation ------------------------------------------------------------------------------
    def record(self, views: list[ViewInputs]) -> dict:
        """What produces the images: prior, models, prompt, seeds, parameters, views."""
        o = self.options
        params = {k: o[k] for k in sorted(o) if k not in ("model", "controlnet", "prompt", "seed",
                                                          "device", "cpu_offload", "vae_tiling",
                                                          "batch_size")}
        seeds = [[seed_for(o["seed"], i, k) for k in range(int(o["samples"]))]
                 for i in range(len(views))]
        models = {"model": str(o["model"]), "controlnet": str(o["controlnet"])}
        return {"prior": self.name, "models": models, "prompt": o["prompt"],
                "seeds": seeds, "parameters": params, "views": view_entries(views)}

    def check_view(self, v: ViewInputs) -> None:
        """Its ``depth`` (H, W) uint8 (near bright) conditions the ControlNet."""
        d = np.asarray(v.depth)
        if d.ndim != 2 or d.dtype != np.uint8 or min(d.shape) < 1:
            raise InputError(f"view '{v.name}': the depth map must be an (H, W) uint8 image, "
                             f"got shape {d.shape} dtype {d.dtype}")

    def _generate(self, views: list[ViewInputs]) -> Guidance:
        import torch

        o = self.options
        pipe = self.pipeline()
        mult = self._latent_multiple(pipe)
        jobs = [(i, k) for i in range(len(views)) for k in range(int(o["samples"]))]
        out_images: dict[tuple[int, int], np.ndarray] = {}
        # one call per batch of images of the same generation size
        by_size: dict[tuple[int, int], list] = {}
        for i, k in jobs:
            size = generation_size(views[i].depth.shape, o["resolution"], mult)
            by_size.setdefault(size, []).append((i, k))
        for (h, w), group in by_size.items():
            controls = {}
            for i in {i for i, _ in group}:
                d = np.asarray(views[i].depth)
                rgb = Image.fromarray(np.repeat(d[:, :, None], 3, axis=2))
                controls[i] = rgb if rgb.size == (w, h) else rgb.resize((w, h), Image.BILINEAR)
            bs = int(o["batch_size"])
            for s in range(0, len(group), bs):
                batch = group[s:s + bs]
                gens = [torch.Generator(device="cpu").manual_seed(seed_for(o["seed"], i, k))
                        for i, k in batch]
                imgs = self._call(pipe, [o["prompt"]] * len(batch), [controls[i] for i, _ in batch],
                                  gens, h, w)
                for (i, k), img in zip(batch, imgs):
                    out_images[(i, k)] = _to_view(img, views[i].depth.shape)
        return Guidance(images=[out_images[j] for j in jobs], view=[i for i, _ in jobs])


def _dtype_kwarg(dtype) -> dict:
    """``{"dtype": ...}`` for diffusers that renamed ``torch_dtype`` (it warns), else ``torch_dtype``."""
    try:
        from diffusers.utils import deprecation_utils

        if hasattr(deprecation_utils, "_TORCH_DTYPE_DEPRECATION_MESSAGE"):
            return {"dtype": dtype}
    except ImportError:
        pass
    return {"torch_dtype": dtype}


def _as_number(key, value, kind, minimum=None):
    try:
        x = kind(value)
        if kind is int and float(value) != x:
            raise ValueError
    except (TypeError, ValueError):
        raise InputError(f"prior option {key} must be a{'n integer' if kind is int else ' number'}, "
                         f"got {value!r}") from None
    if minimum is not None and x < minimum:
        raise InputError(f"prior option {key} must be at least {minimum}, got {value!r}")
    return x


def _to_view(img, shape) -> np.ndarray:
    """(h, w, 3) float in [0, 1] -> (H, W, 3) uint8 at the view's size."""

    a = np.asarray(img, dtype=np.float32)
    if a.ndim == 3 and a.shape[0] in (1, 3) and a.shape[2] not in (1, 3):
        a = a.transpose(1, 2, 0)  # channels-first output of some pipelines
    a = np.nan_to_num(a, nan=0.0)
    u8 = (np.clip(a, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)
    if u8.ndim == 2:
        u8 = np.repeat(u8[:, :, None], 3, axis=2)
    elif u8.shape[2] == 1:
        u8 = np.repeat(u8, 3, axis=2)
    H, W = int(shape[0]), int(shape[1])
    if u8.shape[:2] != (H, W):
        im = Image.fromarray(u8[:, :, :3])
        # area-averaging when shrinking keeps thin grid lines; bicubic when enlarging
        method = Image.BOX if u8.shape[0] >= H else Image.BICUBIC
        u8 = np.asarray(im.resize((W, H), method))
    return np.ascontiguousarray(u8[:, :, :3])
