"""The prompts of the paper (CrossLift appendix "Prompts Used for 2D the Generative Models"), verbatim.

``FLUX_PROMPT`` is the prompt used with the depth ControlNet models (Flux, Stable Diffusion);
``API_PROMPT`` is sent with the untextured render, depth map and normal map of one view to the image
API models (Gemini, OpenAI); ``GRID_PROMPT`` is sent with the 3x2 grids of all six canonical views
(rows Left, Front / Right, Back / Top, Bottom) to Gemini in its grid mode.

The appendix elides two parts of the grid prompt with "..."; :data:`GRID_LAYOUT` and
:data:`GRID_GEOMETRY` fill them with one short paragraph each that describes the layout and the
inputs. Everything else is the paper's text word for word.
"""

from __future__ import annotations

__all__ = ["FLUX_PROMPT", "API_PROMPT", "GRID_PROMPT", "GRID_LAYOUT", "GRID_GEOMETRY"]

FLUX_PROMPT = (
    "A 3D render of an object with a wireframe quad mesh, equally sized quads, large quads, "
    "straight lines, only quads, evenly spaced quadrilateral lines, anti-aliased lines, sharp, "
    "no shading, technical CAD illustration, white background."
)

API_PROMPT = (
    "Given this untextured render, depth map, and normal map, give me an image from the exact "
    "same camera view but with a wireframe quad mesh. Make the quad grid lines black, the mesh "
    "light gray, and the background white."
)

# Filled in for the first "..." of the appendix: what the grid cells are.
GRID_LAYOUT = (
    "The grid has 3 rows and 2 columns of equally sized cells: the top row holds the Left view "
    "(top-left) and the Front view (top-right), the middle row the Right view (middle-left) and "
    "the Back view (middle-right), the bottom row the Top view (bottom-left) and the Bottom view "
    "(bottom-right). The input grids are, in order, the untextured renders, the depth maps and "
    "the normal maps of these views. Give me one image with the same 3x2 grid layout and the same "
    "size, in which every view is seen from the exact same camera as in the input but with a "
    "wireframe quad mesh. Make the quad grid lines black, the mesh light gray, and the background "
    "white."
)

# Filled in for the second "...": keep the geometry of each cell.
GRID_GEOMETRY = (
    "KEEP THE GEOMETRY:\n"
    "    - Every view must keep the exact silhouette, position and size of the object in its cell\n"
    "    - Do not move, rotate, crop or rescale any view, and do not change the grid layout"
)

GRID_PROMPT = (
    "Each input image is a 3x2 grid containing 6 views of a 3D object.\n"
    + GRID_LAYOUT
    + "\n"
    "TEXTURE ALL 6 VIEWS - NO EXCEPTIONS:\n"
    "    - The Left view (top-left) MUST be fully textured with a wireframe quad mesh\n"
    "    - The Front view (top-right) MUST be fully textured with a wireframe quad mesh\n"
    "    - The Right view (middle-left) MUST be fully textured with a wireframe quad mesh\n"
    "    - The Back view (middle-right) MUST be fully textured with a wireframe quad mesh\n"
    "    - The Top view (bottom-left) MUST be fully textured with a wireframe quad mesh\n"
    "    - The Bottom view (bottom-right) MUST be fully textured with a wireframe quad mesh\n"
    "    - DO NOT leave any view untextured, or partially textured\n"
    "    - Every single view must show the wireframe quad mesh texture\n"
    + GRID_GEOMETRY
    + "\n"
    "VISUAL CONSISTENCY:\n"
    "    - The Left view (top-left) and Right view (middle-left) must show opposite sides of the "
    "same object with consistent texturing\n"
    "    - The Front view (top-right) and Back view (middle-right) must show opposite sides with "
    "consistent texturing\n"
    "    - The Top view (bottom-left) and Bottom view (bottom-right) must show opposite sides with "
    "consistent texturing\n"
    "    - Surface details, patterns, and colors must align logically between adjacent views\n"
    "    - The object should appear as the same 3D object viewed from different angles, not as "
    "different objects"
)
