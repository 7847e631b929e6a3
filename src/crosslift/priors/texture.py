"""The ``texture`` prior: the textured render of every view is the guidance image.

CrossLift's texture-aligned quads application (Sec. 4.5): the edges of a texture (patches, stripes,
painted lines) define the alignment directions, so quads follow the texture. The guidance of a
view is the unlit textured render of :func:`crosslift.views.render.textured_image`, which shows texture
colour changes only (no shading gradients).
"""

from __future__ import annotations

from crosslift.errors import ImageError
from crosslift.priors.base import Guidance, Prior, register_prior
from crosslift.views.render import ViewInputs

__all__ = ["TexturePrior"]


@register_prior("texture")
class TexturePrior(Prior):
    """Guidance = the textured render of each view (needs a mesh with UVs and a texture)."""

    cheap_redraw = True  # drawn from the mesh: a redraw is a render
    # the texture's own lines, not a quad layout: no family balance (measured: on the barber pole
    # the balance tilts the field where the stripes meet the rims, and quads crossed them)
    draws_layout = False

    def guidance(self, views: list[ViewInputs], out_dir: str | None = None) -> Guidance:
        """Return the views' textured renders.

        Raises
        ------
        ImageError
            When the mesh has no texture (no UV coordinates or no texture image), or the texture
            is a single colour.
        """
        if not views:
            raise ImageError("the texture prior got no views; render at least one view")
        missing = [v.name for v in views if getattr(v, "textured", None) is None]
        if missing:
            raise ImageError("the texture prior needs a textured mesh, but the views have no textured render "
                             "(the mesh has no UV coordinates or no texture image); pass --texture PNG with a "
                             "mesh that has UVs, or use another prior")
        images = [v.textured for v in views]
        # a plain-colour texture gives no edges to align to
        mask_spread = [int(im[v.raster.mask].max()) - int(im[v.raster.mask].min())
                       for im, v in zip(images, views) if v.raster.mask.any()]
        if mask_spread and max(mask_spread) < 8:
            raise ImageError("the mesh's texture is a single colour, so it has no edges to align quads to; "
                             "pass --texture PNG with a patterned texture")
        return Guidance(images=list(images), view=list(range(len(views))),
                        record=dict(prior="texture", views=[v.name for v in views]))
