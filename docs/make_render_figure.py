"""Make the renderer's README picture (run: ``python docs/make_render_figure.py``).

``images/render_torus.png``: the notes' torus scene with the brick normal map, shadows on, beside
the same height map as real displacement (``normaltools render bump-vs-displaced``), 2 × 256×192.
"""

from __future__ import annotations

from pathlib import Path

HERE = Path(__file__).resolve().parent


def main():
    from normaltools.cli.render import write_picture
    from normaltools.render import bump_vs_displaced_scenes, render, side_by_side

    scenes = bump_vs_displaced_scenes(size=(256, 192), segments=(384, 128))
    image = side_by_side([render(scene, shadows=True, supersample=2).image for scene in scenes], gap=4)
    target = HERE / "images" / "render_torus.png"
    write_picture(target, image)
    print(f"wrote {target}")


if __name__ == "__main__":
    main()
