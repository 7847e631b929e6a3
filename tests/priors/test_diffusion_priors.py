"""The depth-ControlNet priors (flux, sd) on tiny pipelines built here from configs (random weights).

Nothing is downloaded: the tokenizers are built from a small in-memory vocabulary, the models from
small configs. The real diffusers code path runs on the CPU.
"""

from __future__ import annotations

import json
import re
import string
import sys

import numpy as np
import pytest

torch = pytest.importorskip("torch")
diffusers = pytest.importorskip("diffusers")
transformers = pytest.importorskip("transformers")

from crosslift.errors import DependencyError, InputError  # noqa: E402
from crosslift.priors import get_prior  # noqa: E402
from crosslift.priors.diffusion_common import generation_size, seed_for  # noqa: E402
from crosslift.priors.prompts import FLUX_PROMPT  # noqa: E402
from crosslift.views.render import ViewInputs  # noqa: E402

# the real diffusers pipelines run (tiny ones, on the CPU): 1 to 60 s a test
pytestmark = pytest.mark.slow

H, W = 24, 40  # view size; generated at 32 px on the long side


# --- tiny components -------------------------------------------------------------------------------
def _clip_tokenizer():
    vocab = {"<|startoftext|>": 0, "<|endoftext|>": 1}
    for c in string.ascii_lowercase + string.digits + ",.-":
        vocab[c] = len(vocab)
        vocab[c + "</w>"] = len(vocab)
    return transformers.CLIPTokenizer(vocab=vocab, merges=[], model_max_length=16)


def _t5_tokenizer():
    vocab = [("<pad>", 0.0), ("</s>", 0.0), ("<unk>", 0.0), ("\u2581", -2.0)]
    vocab += [(c, -3.0) for c in string.ascii_lowercase + string.digits + ",.-"]
    return transformers.T5Tokenizer(vocab=vocab, extra_ids=0, model_max_length=16)


def _clip_text(projection=False):
    cfg = transformers.CLIPTextConfig(bos_token_id=0, eos_token_id=1, pad_token_id=1, vocab_size=100,
                                      hidden_size=32, intermediate_size=37, num_attention_heads=4,
                                      num_hidden_layers=1, projection_dim=32, hidden_act="gelu")
    cls = transformers.CLIPTextModelWithProjection if projection else transformers.CLIPTextModel
    return cls(cfg)


def _vae(blocks, latent_channels, **extra):
    return diffusers.AutoencoderKL(**extra,
        in_channels=3, out_channels=3, block_out_channels=(4,) * blocks,
        down_block_types=("DownEncoderBlock2D",) * blocks, up_block_types=("UpDecoderBlock2D",) * blocks,
        layers_per_block=1, latent_channels=latent_channels, norm_num_groups=1, sample_size=32)


def _ready(pipe):
    # models built from configs start in training mode (dropout on); loaded ones are in eval mode
    for comp in pipe.components.values():
        if isinstance(comp, torch.nn.Module):
            comp.eval()
    pipe.set_progress_bar_config(disable=True)
    return pipe


def tiny_flux(hint_block: bool):
    """Flux ControlNet pipeline; ``hint_block``: XLabs-style ControlNet that reads the image itself
    (else InstantX/Shakker-style, fed the VAE latents of the image)."""
    torch.manual_seed(0)
    dims = dict(patch_size=1, in_channels=4, num_layers=1, attention_head_dim=16, num_attention_heads=2,
                joint_attention_dim=32, pooled_projection_dim=32, axes_dims_rope=[4, 4, 8])
    transformer = diffusers.FluxTransformer2DModel(num_single_layers=1, **dims)
    # the hint block downsamples 8x; with a 3-block VAE (factor 4) and 2x2 packing the token grids match
    controlnet = diffusers.FluxControlNetModel(num_single_layers=0, **dims,
                                               conditioning_embedding_channels=4 if hint_block else None)
    t5 = transformers.T5EncoderModel(transformers.T5Config(
        vocab_size=100, d_model=32, d_kv=8, d_ff=37, num_layers=1, num_heads=4,
        decoder_start_token_id=0, pad_token_id=0, eos_token_id=1))
    pipe = diffusers.FluxControlNetPipeline(
        scheduler=diffusers.FlowMatchEulerDiscreteScheduler(), text_encoder=_clip_text(),
        tokenizer=_clip_tokenizer(), text_encoder_2=t5, tokenizer_2=_t5_tokenizer(),
        transformer=transformer, vae=_vae(3, 1, shift_factor=0.0609, scaling_factor=1.5035), controlnet=controlnet)
    return _ready(pipe)


def tiny_sd():
    torch.manual_seed(0)
    blocks = dict(block_out_channels=(4, 8), layers_per_block=1, cross_attention_dim=32, norm_num_groups=1,
                  attention_head_dim=2)
    unet = diffusers.UNet2DConditionModel(
        sample_size=16, in_channels=4, out_channels=4, down_block_types=("DownBlock2D", "CrossAttnDownBlock2D"),
        up_block_types=("CrossAttnUpBlock2D", "UpBlock2D"), **blocks)
    controlnet = diffusers.ControlNetModel(
        in_channels=4, down_block_types=("DownBlock2D", "CrossAttnDownBlock2D"),
        conditioning_embedding_out_channels=(4, 8), **blocks)
    pipe = diffusers.StableDiffusionControlNetPipeline(
        vae=_vae(2, 4), text_encoder=_clip_text(), tokenizer=_clip_tokenizer(), unet=unet,
        controlnet=controlnet, scheduler=diffusers.DDIMScheduler(), safety_checker=None,
        feature_extractor=None, requires_safety_checker=False)
    return _ready(pipe)


def tiny_sdxl():
    torch.manual_seed(0)
    # cross attention over both text encoders (32 + 32); time ids (6 x 8) + pooled text (32)
    common = dict(block_out_channels=(4, 8), layers_per_block=1, cross_attention_dim=64, norm_num_groups=1,
                  attention_head_dim=2, use_linear_projection=True, addition_embed_type="text_time",
                  addition_time_embed_dim=8, projection_class_embeddings_input_dim=6 * 8 + 32,
                  down_block_types=("DownBlock2D", "CrossAttnDownBlock2D"), in_channels=4)
    unet = diffusers.UNet2DConditionModel(sample_size=16, out_channels=4,
                                          up_block_types=("CrossAttnUpBlock2D", "UpBlock2D"), **common)
    controlnet = diffusers.ControlNetModel(conditioning_embedding_out_channels=(4, 8), **common)
    pipe = diffusers.StableDiffusionXLControlNetPipeline(
        vae=_vae(2, 4), text_encoder=_clip_text(), tokenizer=_clip_tokenizer(),
        text_encoder_2=_clip_text(projection=True), tokenizer_2=_clip_tokenizer(), unet=unet,
        controlnet=controlnet, scheduler=diffusers.EulerDiscreteScheduler())
    return _ready(pipe)


def make_views(n=3, seed=1):
    rng = np.random.default_rng(seed)
    names = ["left", "front", "right", "back", "top", "bottom"]
    views = []
    for i in range(n):
        depth = rng.integers(0, 256, (H, W), dtype=np.uint8)
        views.append(ViewInputs(name=names[i], camera=None, raster=None, depth=depth,
                                normal=rng.integers(0, 256, (H, W, 3), dtype=np.uint8),
                                render=np.full((H, W, 3), 200, np.uint8)))
    return views


FAST = dict(steps=1, resolution=32)
FLUX_FAST = dict(FAST, max_sequence_length=16)


def _resized_depth(depth, h, w):
    """The control image the prior hands to the pipeline, in [0, 1], (3, h, w)."""
    from PIL import Image

    im = Image.fromarray(np.repeat(depth[:, :, None], 3, axis=2)).resize((w, h), Image.BILINEAR)
    return np.asarray(im, dtype=np.float32).transpose(2, 0, 1) / 255.0


def _spy(module, store, key):
    def hook(mod, args, kwargs):
        store.append(kwargs[key].detach().float().cpu().numpy())

    return module.register_forward_pre_hook(hook, with_kwargs=True)


# --- helpers -----------------------------------------------------------------------------------------
def test_generation_size_keeps_aspect_on_the_latent_grid():
    assert generation_size((24, 40), 32, 8) == (16, 32)
    assert generation_size((512, 512), 1024, 16) == (1024, 1024)
    h, w = generation_size((300, 500), 1024, 16)
    assert w == 1024 and h % 16 == 0 and abs(h / w - 0.6) < 16 / 1024
    assert generation_size((1, 1000), 64, 16) == (16, 64)  # never below one latent cell
    assert seed_for(7, 2, 0) == 9 and seed_for(7, 2, 1) == 1009


# --- flux ----------------------------------------------------------------------------------------------
def test_flux_depth_maps_reach_the_controlnet():
    pipe = tiny_flux(hint_block=True)
    seen = []
    _spy(pipe.controlnet, seen, "controlnet_cond")
    views = make_views(3)
    prior = get_prior("flux", pipeline=pipe, batch_size=2, **FLUX_FAST)
    g = prior.guidance(views)
    h, w = generation_size((H, W), 32, 8)
    # 2 pipeline calls (batches of 2 and 1) x 1 step: the ControlNet sees each view's depth map
    conds = np.concatenate(seen, axis=0)
    assert conds.shape == (3, 3, h, w)
    for i, v in enumerate(views):
        np.testing.assert_allclose(conds[i], 2.0 * _resized_depth(v.depth, h, w) - 1.0, atol=1e-6)
    assert g.view == [0, 1, 2]
    assert all(im.shape == (H, W, 3) and im.dtype == np.uint8 for im in g.images)
    assert g.record["prompt"] == FLUX_PROMPT and g.record["prior"] == "flux"


def test_flux_vae_controlnet_encodes_the_depth_maps():
    pipe = tiny_flux(hint_block=False)
    encoded, conds = [], []
    _spy(pipe.controlnet, conds, "controlnet_cond")
    pipe.vae.encoder.register_forward_pre_hook(lambda m, a: encoded.append(a[0].detach().numpy()))
    views = make_views(2)
    get_prior("flux", pipeline=pipe, batch_size=2, **FLUX_FAST).guidance(views)
    h, w = generation_size((H, W), 32, 8)
    x = encoded[0]
    assert x.shape == (2, 3, h, w)
    for i, v in enumerate(views):
        np.testing.assert_allclose(x[i], 2.0 * _resized_depth(v.depth, h, w) - 1.0, atol=1e-6)
    # packed latents of the two depth maps, one token per 2x2 latent cell (VAE factor 4)
    assert conds[0].shape == (2, (h // 8) * (w // 8), 4)
    assert not np.allclose(conds[0][0], conds[0][1])


def test_flux_seeds_samples_and_determinism():
    views = make_views(2)
    g1 = get_prior("flux", pipeline=tiny_flux(True), samples=2, seed=5, **FLUX_FAST).guidance(views)
    assert g1.view == [0, 0, 1, 1]
    assert g1.record["seeds"] == [[5, 1005], [6, 1006]]
    assert len(g1.images) == 4 and all(im.shape == (H, W, 3) for im in g1.images)
    # two samples of one view come from different seeds, so they differ
    assert np.abs(g1.images[0].astype(int) - g1.images[1]).max() > 0
    g2 = get_prior("flux", pipeline=tiny_flux(True), samples=2, seed=5, **FLUX_FAST).guidance(views)
    for a, b in zip(g1.images, g2.images):
        np.testing.assert_array_equal(a, b)
    g3 = get_prior("flux", pipeline=tiny_flux(True), samples=1, seed=6, **FLUX_FAST).guidance(views)
    # view 0 with seed 6 is view 1 of the seed-5 run's seed: a different image
    assert np.abs(g3.images[0].astype(int) - g1.images[0]).max() > 0


class _Forbidden:
    """A pipeline that must not run (the cache must answer)."""

    vae_scale_factor = 4

    def __call__(self, *a, **k):
        raise AssertionError("the pipeline ran although the cached images should have been reused")


def test_flux_record_written_and_reused(tmp_path):
    views = make_views(2)
    opts = dict(FLUX_FAST, samples=2, seed=3)
    g = get_prior("flux", pipeline=tiny_flux(True), **opts).guidance(views, out_dir=tmp_path)
    gdir = tmp_path / "guidance"
    files = sorted(p.name for p in gdir.glob("*.png"))
    assert files == ["front_s0.png", "front_s1.png", "left_s0.png", "left_s1.png"]
    rec = json.loads((gdir / "record.json").read_text())
    assert rec["prior"] == "flux" and rec["prompt"] == FLUX_PROMPT
    assert rec["models"]["model"] == "black-forest-labs/FLUX.1-dev"
    assert rec["models"]["controlnet"] == "Shakker-Labs/FLUX.1-dev-ControlNet-Depth"
    assert rec["seeds"] == [[3, 1003], [4, 1004]]
    assert rec["parameters"]["steps"] == 1 and rec["parameters"]["samples"] == 2
    assert [e["file"] for e in rec["images"]] == ["left_s0.png", "left_s1.png", "front_s0.png", "front_s1.png"]

    forbidden = _Forbidden()
    again = get_prior("flux", pipeline=forbidden, **opts).guidance(views, out_dir=tmp_path)
    assert again.view == g.view
    for a, b in zip(g.images, again.images):
        np.testing.assert_array_equal(a, b)
    # another prompt is another record: generated again, and the stale files are replaced
    with pytest.raises(AssertionError, match="pipeline ran"):
        get_prior("flux", pipeline=forbidden, prompt="quads", **opts).guidance(views, out_dir=tmp_path)
    g1 = get_prior("flux", pipeline=tiny_flux(True), **dict(opts, samples=1)).guidance(views, out_dir=tmp_path)
    assert sorted(p.name for p in gdir.glob("*.png")) == ["front_s0.png", "left_s0.png"]
    np.testing.assert_array_equal(g1.images[0], g.images[0])  # same seed, same sample 0
    # a changed depth map is a cache miss
    views[0].depth = views[0].depth[::-1].copy()
    with pytest.raises(AssertionError, match="pipeline ran"):
        get_prior("flux", pipeline=forbidden, **dict(opts, samples=1)).guidance(views, out_dir=tmp_path)


def test_flux_loads_from_local_folders(tmp_path):
    pipe = tiny_flux(True)
    pipe.save_pretrained(tmp_path / "base")
    pipe.controlnet.save_pretrained(tmp_path / "cn")
    views = make_views(2)
    ref = get_prior("flux", pipeline=pipe, **FLUX_FAST).guidance(views)
    prior = get_prior("flux", model=str(tmp_path / "base"), controlnet=str(tmp_path / "cn"), vae_tiling=True,
                      cpu_offload="model", **FLUX_FAST)
    with pytest.warns(RuntimeWarning, match="CPU") as caught:
        g = prior.guidance(views)
    assert any("cpu_offload=model needs a CUDA GPU" in str(w.message) for w in caught)
    assert type(prior.pipeline()).__name__ == "FluxControlNetPipeline"
    assert prior.pipeline().vae.use_tiling and prior.pipeline().transformer.dtype == torch.float32
    assert prior.pipeline().controlnet.input_hint_block is not None
    for a, b in zip(ref.images, g.images):
        np.testing.assert_array_equal(a, b)


def _fake_hub_cache(root, repo, model):
    """Lay ``model`` out as the hub cache does (refs/main -> snapshots/REV), as `hf download` would."""
    rev = "0" * 40
    d = root / ("models--" + repo.replace("/", "--"))
    (d / "refs").mkdir(parents=True)
    (d / "refs" / "main").write_text(rev)
    model.save_pretrained(d / "snapshots" / rev)


def test_flux_loads_hub_ids_from_the_local_cache_only(tmp_path):
    pipe = tiny_flux(False)
    _fake_hub_cache(tmp_path, "crosslift-test/tiny-flux", pipe)
    _fake_hub_cache(tmp_path, "crosslift-test/tiny-flux-cn", pipe.controlnet)
    prior = get_prior("flux", model="crosslift-test/tiny-flux", controlnet="crosslift-test/tiny-flux-cn",
                      cache_dir=str(tmp_path), **FLUX_FAST)
    with pytest.warns(RuntimeWarning, match="CPU"):
        g = prior.guidance(make_views(1))
    assert prior.pipeline().controlnet.input_hint_block is None and g.images[0].shape == (H, W, 3)
    with pytest.raises(DependencyError, match=re.escape(f"not in the local Hugging Face cache ({tmp_path})")):
        get_prior("flux", model="crosslift-test/tiny-flux", controlnet="crosslift-test/other-cn",
                  cache_dir=str(tmp_path))


def test_flux_missing_weights_say_what_to_download(tmp_path):
    # checked when the prior is chosen, before any rendering
    with pytest.raises(DependencyError) as err:
        get_prior("flux", model="crosslift-test/no-such-flux-model", **FLUX_FAST)
    msg = str(err.value)
    assert msg.startswith("Flux base model 'crosslift-test/no-such-flux-model' is not in the local Hugging Face cache")
    assert "hf download crosslift-test/no-such-flux-model" in msg and "--model (prior option model=PATH)" in msg
    assert "\n" not in msg
    tiny_flux(True).save_pretrained(tmp_path / "base")
    with pytest.raises(DependencyError, match="hf download crosslift-test/no-such-cn.*--controlnet"):
        get_prior("flux", model=str(tmp_path / "base"), controlnet="crosslift-test/no-such-cn", **FLUX_FAST)
    with pytest.raises(DependencyError, match="gated"):
        get_prior("flux", controlnet=str(tmp_path / "base"), **FLUX_FAST)  # the default FLUX.1-dev id
    with pytest.raises(DependencyError, match="does not exist"):
        get_prior("flux", model=str(tmp_path / "missing-dir") + "/", **FLUX_FAST)
    # a folder that is there but holds no model: found at load time
    (tmp_path / "cn").mkdir()
    prior = get_prior("flux", model=str(tmp_path / "base"), controlnet=str(tmp_path / "cn"), **FLUX_FAST)
    with pytest.warns(RuntimeWarning), pytest.raises(DependencyError, match="save_pretrained"):
        prior.guidance(make_views(1))


def test_bad_options_are_input_errors():
    with pytest.raises(InputError, match="no option colour"):
        get_prior("flux", colour="red")
    with pytest.raises(InputError, match="samples must be at least 1"):
        get_prior("flux", samples=0)
    with pytest.raises(InputError, match="steps must be an integer"):
        get_prior("sd", steps="many")
    with pytest.raises(InputError, match="cpu_offload"):
        get_prior("sd", cpu_offload="disk")
    # options given as text (from a command line) are converted
    p = get_prior("sd", pipeline=_Forbidden(), steps="3", guidance_scale="2.5", vae_tiling="true")
    assert p.options["steps"] == 3 and p.options["guidance_scale"] == 2.5 and p.options["vae_tiling"] is True
    bad = make_views(1)
    bad[0].depth = bad[0].depth.astype(np.float32)
    with pytest.raises(InputError, match="uint8"):
        get_prior("flux", pipeline=_Forbidden()).guidance(bad)


@pytest.mark.parametrize("name", ["flux", "sd"])
def test_missing_extra_names_it(monkeypatch, name):
    monkeypatch.setitem(sys.modules, "diffusers", None)
    with pytest.raises(DependencyError, match=r"crosslift\[diffusion\]"):
        get_prior(name)


# --- sd -------------------------------------------------------------------------------------------------
def test_sd_depth_maps_reach_the_controlnet_and_seeds_repeat():
    pipe = tiny_sd()
    seen = []
    _spy(pipe.controlnet, seen, "controlnet_cond")
    views = make_views(3)
    g = get_prior("sd", pipeline=pipe, batch_size=3, seed=11, **FAST).guidance(views)
    h, w = generation_size((H, W), 32, pipe.vae_scale_factor)
    cond = seen[0]
    # classifier-free guidance runs the batch twice (unconditional, conditional): both see the depth
    assert cond.shape == (6, 3, h, w)
    for i, v in enumerate(views):
        expected = _resized_depth(v.depth, h, w)
        np.testing.assert_allclose(cond[i], expected, atol=1e-6)
        np.testing.assert_allclose(cond[3 + i], expected, atol=1e-6)
    assert g.view == [0, 1, 2] and all(im.shape == (H, W, 3) for im in g.images)
    again = get_prior("sd", pipeline=tiny_sd(), batch_size=1, seed=11, **FAST).guidance(views)
    for a, b in zip(g.images, again.images):
        # batched and one-by-one runs agree up to float rounding: each image has its own generator
        assert np.abs(a.astype(int) - b).max() <= 2
    assert g.record["models"]["controlnet"] == "lllyasviel/control_v11f1p_sd15_depth"


def test_sd_loads_from_local_folder_and_caches(tmp_path):
    pipe = tiny_sd()
    pipe.save_pretrained(tmp_path / "base")
    pipe.controlnet.save_pretrained(tmp_path / "cn")
    views = make_views(2)
    prior = get_prior("sd", model=str(tmp_path / "base"), controlnet=str(tmp_path / "cn"), device="cpu",
                      samples=2, **FAST)
    assert prior.xl is False
    with pytest.warns(RuntimeWarning, match="CPU"):
        g = prior.guidance(views, out_dir=tmp_path / "out")
    assert isinstance(prior.pipeline(), diffusers.StableDiffusionControlNetPipeline)
    assert g.view == [0, 0, 1, 1]
    rec = json.loads((tmp_path / "out" / "guidance" / "record.json").read_text())
    assert rec["prior"] == "sd" and rec["models"]["model"] == str(tmp_path / "base")
    again = get_prior("sd", model=str(tmp_path / "base"), controlnet=str(tmp_path / "cn"), device="cpu",
                      samples=2, **FAST)
    again._pipeline = _Forbidden()  # the cache must answer before any loading
    g2 = again.guidance(views, out_dir=tmp_path / "out")
    for a, b in zip(g.images, g2.images):
        np.testing.assert_array_equal(a, b)


def test_sdxl_from_a_local_folder(tmp_path):
    pipe = tiny_sdxl()
    seen = []
    _spy(pipe.controlnet, seen, "controlnet_cond")
    views = make_views(2)
    prior = get_prior("sd", pipeline=pipe, batch_size=2, **FAST)
    assert prior.xl is True  # from the pipeline's class
    g = prior.guidance(views)
    h, w = generation_size((H, W), 32, pipe.vae_scale_factor)
    for i, v in enumerate(views):
        np.testing.assert_allclose(seen[0][2 + i], _resized_depth(v.depth, h, w), atol=1e-6)
    assert g.record["models"]["controlnet"] == "diffusers/controlnet-depth-sdxl-1.0"
    assert g.record["parameters"]["conditioning_scale"] == 0.5
    pipe.save_pretrained(tmp_path / "xl")
    pipe.controlnet.save_pretrained(tmp_path / "cn")
    loaded = get_prior("sd", model=str(tmp_path / "xl"), controlnet=str(tmp_path / "cn"), batch_size=2, **FAST)
    assert loaded.xl is True  # from the folder's model_index.json
    with pytest.warns(RuntimeWarning, match="CPU"):
        g2 = loaded.guidance(views)
    assert isinstance(loaded.pipeline(), diffusers.StableDiffusionXLControlNetPipeline)
    for a, b in zip(g.images, g2.images):
        np.testing.assert_array_equal(a, b)


def test_views_of_different_sizes_are_generated_in_their_own_batches():
    pipe = tiny_sd()
    seen = []
    _spy(pipe.controlnet, seen, "controlnet_cond")
    views = make_views(3)
    views[1].depth = np.ascontiguousarray(np.tile(views[1].depth, (2, 1))[:40, :24])  # a 40 x 24 view
    g = get_prior("sd", pipeline=pipe, batch_size=3, **FAST).guidance(views)
    assert [im.shape for im in g.images] == [(H, W, 3), (40, 24, 3), (H, W, 3)]
    # one call for the two 24 x 40 views, one for the 40 x 24 view (each batch doubled by CFG)
    (h, w), m = generation_size((H, W), 32, pipe.vae_scale_factor), pipe.vae_scale_factor
    assert (h, w) == (20, 32) and generation_size((40, 24), 32, m) == (32, 20)
    assert sorted(c.shape for c in seen) == [(2, 3, 32, 20), (4, 3, 20, 32)]


def test_field_command_with_sd_prior_reuses_generated_images(tmp_path, capsys):
    """The whole chain from the command line with a (tiny, local) SD ControlNet, twice."""
    import trimesh

    from crosslift.cli import main
    from crosslift.io.fieldfiles import load_field

    pipe = tiny_sd()
    pipe.save_pretrained(tmp_path / "base")
    pipe.controlnet.save_pretrained(tmp_path / "cn")
    mesh = tmp_path / "sphere.obj"
    trimesh.creation.icosphere(2).export(mesh)
    argv = ["field", str(mesh), "-o", str(tmp_path / "out"), "--prior", "sd", "--model", str(tmp_path / "base"),
            "--controlnet", str(tmp_path / "cn"), "--resolution", "64", "--views", "2", "--steps", "1",
            "--samples", "2", "--prior-option", "device=cpu"]
    assert main(argv) == 0
    first = capsys.readouterr().err
    # the CLI turns library warnings into one [crosslift] line
    assert "warning: the 'sd' prior runs on the CPU" in first
    assert "reused from" not in first
    assert len(list((tmp_path / "out" / "views").glob("*_guidance.png"))) == 4  # 2 views x 2 samples
    assert len(list((tmp_path / "out" / "views").glob("*_s1_guidance.png"))) == 2
    assert main(argv) == 0
    second = capsys.readouterr().err
    assert "reused from" in second and "runs on the CPU" not in second  # the pipeline is never loaded
    assert np.allclose(np.abs(load_field(tmp_path / "out" / "field.npz").power), 1)


def test_generated_priors_refuse_empty_and_misshapen_views():
    from dataclasses import replace

    from crosslift.errors import InputError

    sd = get_prior("sd", pipeline=tiny_sd(), **FAST)
    api = get_prior("openai", api_key="k")
    for prior in (sd, api):
        with pytest.raises(InputError, match="got no views"):
            prior.guidance([])
    v = make_views(1)[0]
    with pytest.raises(InputError, match="depth map must be an"):
        sd.guidance([replace(v, depth=np.zeros((H, W, 3), np.uint8))])
    with pytest.raises(InputError, match="must have one size"):
        api.guidance([replace(v, normal=np.zeros((H + 2, W, 3), np.uint8))])
