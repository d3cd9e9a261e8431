"""Renders a porous cloth coloured by saturation, with the fluid as points,
from a `soak run` output (ParaView's own XDMF reader; docs/output-format.md).

  pvpython bench/render_saturation.py OUT/SCENE.xdmf PNG [--time T] [--side] [--no-walls]
  (headless: xvfb-run -a pvpython ...)

The last frame unless --time is given; --side looks along +y from just above the cloth's
edge (a hammock's sag) instead of from a corner; --no-walls leaves out the boundary samples
and shapes (a tank around the scene hides it otherwise).
"""
import argparse

from paraview.simple import *  # noqa: F401,F403 (pvpython)


def main():
    p = argparse.ArgumentParser()
    p.add_argument("xdmf")
    p.add_argument("png")
    p.add_argument("--time", type=float, default=None)
    p.add_argument("--side", action="store_true")
    p.add_argument("--no-walls", action="store_true")
    a = p.parse_args()
    reader = XDMFReader(FileNames=[a.xdmf])
    reader.UpdatePipelineInformation()
    t = a.time if a.time is not None else reader.TimestepValues[-1]
    view = GetActiveViewOrCreate("RenderView")
    view.ViewSize = [1000, 700]
    view.ViewTime = t
    view.Background = [1, 1, 1]
    try:
        view.UseColorPaletteForBackground = 0
    except AttributeError:
        pass
    # every grid of the frame: the cloth coloured by its nodes' saturation; the
    # fluid has no such array and takes the NaN colour (grey points)
    src = reader
    if a.no_walls:  # only the fluid and the cloths: their blocks at t, by the names the hierarchy gives them
        from paraview import servermanager
        reader.UpdatePipeline(t)
        data = servermanager.Fetch(reader)
        keep = []
        for i in range(data.GetNumberOfBlocks()):
            name = data.GetMetaData(i).Get(data.NAME())  # "fluid[23]": the node is "fluid23"
            if name.startswith("fluid") or name.startswith("cloth"):
                keep.append("/Root/" + "".join(ch for ch in name if ch.isalnum() or ch == "_"))
        src = ExtractBlock(Input=reader, Selectors=keep)
    d = Show(src, view)
    ColorBy(d, ("POINTS", "saturation"))
    lut = GetColorTransferFunction("saturation")
    lut.ApplyPreset("Blues", True)
    lut.RescaleTransferFunction(0.0, 1.2)
    if lut.RGBPoints[1] < lut.RGBPoints[-3]:  # dry light, wet dark
        lut.InvertTransferFunction()
    lut.NanColor = [0.6, 0.6, 0.6]
    d.AmbientColor = d.DiffuseColor = [0.6, 0.6, 0.6]
    d.PointSize = 3
    d.SetScalarBarVisibility(view, True)
    bar = GetScalarBar(lut, view)
    bar.Title = "saturation"
    bar.ComponentTitle = ""
    bar.TitleColor = bar.LabelColor = [0, 0, 0]
    view.CameraPosition = [0.0, -1.5, 0.3] if a.side else [0.9, -1.1, 0.7]
    view.CameraFocalPoint = [0, 0, -0.02]
    view.CameraViewUp = [0, 0, 1]
    view.ResetCamera(False)
    Render(view)
    SaveScreenshot(a.png, view, ImageResolution=[1000, 700])
    print(f"wrote {a.png} at t = {t:.3f} s")


if __name__ == "__main__":
    main()
