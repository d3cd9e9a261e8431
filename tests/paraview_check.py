"""Opens a `soak run` output with ParaView's own XDMF readers (pvpython).

Usage: pvpython tests/paraview_check.py OUT/INDEX.xdmf [--fluid-arrays velocity,density,mass,id]

Every reader (XDMFReader, Xdmf3ReaderS, Xdmf3ReaderT) must list every time
step the index names, and at each one give every block points, cells (one
per particle for a point set) and the arrays the index names, with no error
or warning from VTK.  Exit 0 when all holds, 1 with the reasons otherwise.
"""
import os
import re
import sys
import tempfile

from paraview import servermanager as sm
from paraview import simple
from vtkmodules.vtkCommonCore import vtkOutputWindow, vtkStringOutputWindow


def blocks(data, name=""):
    """(name, dataset) of every leaf of a composite dataset."""
    if data.IsA("vtkMultiBlockDataSet"):
        for i in range(data.GetNumberOfBlocks()):
            meta = data.GetMetaData(i)
            child = meta.Get(data.NAME()) if meta and meta.Has(data.NAME()) else str(i)
            b = data.GetBlock(i)
            if b is not None:
                yield from blocks(b, child)
    elif data.IsA("vtkMultiPieceDataSet"):
        for i in range(data.GetNumberOfPieces()):
            if data.GetPiece(i) is not None:
                yield from blocks(data.GetPiece(i), name)
    else:
        yield name, data


def main():
    index = sys.argv[1]
    text = open(index).read()
    times = sorted({float(t) for t in re.findall(r'<Time Value="([^"]+)"', text)})
    # the arrays each named grid carries, from the index
    expect = {}
    for grid, body in re.findall(r'<Grid Name="([^"]+)" GridType="Uniform">(.*?)</Grid>', text, re.S):
        expect.setdefault(grid, set()).update(re.findall(r'<Attribute Name="([^"]+)"', body))
    # VTK's messages (and, under pvpython, Python's own output) go to `log`
    # until the readers are done
    console = vtkOutputWindow.GetInstance()
    log = vtkStringOutputWindow()
    vtkOutputWindow.SetInstance(log)
    problems, report = [], []
    for reader, key in (("XDMFReader", "FileNames"), ("Xdmf3ReaderS", "FileName"), ("Xdmf3ReaderT", "FileName")):
        r = getattr(simple, reader)(**{key: [index]})
        r.UpdatePipelineInformation()
        got = [float(t) for t in r.TimestepValues] if times else []
        if [round(t, 9) for t in got] != [round(t, 9) for t in times]:
            problems.append(f"{reader}: time steps {got}, the index names {times}")
        seen, arrays_seen = set(), set()
        for t in times or [0.0]:
            r.UpdatePipeline(t)
            for name, d in blocks(sm.Fetch(r)):
                name = re.sub(r"\[\d+\]$", "", name)  # the readers number repeated names: fluid[3]
                seen.add(name)
                n, cells = d.GetNumberOfPoints(), d.GetNumberOfCells()
                if n == 0 or cells == 0:
                    problems.append(f"{reader} t={t} {name}: {n} points, {cells} cells")
                arrays = {d.GetPointData().GetArrayName(i) for i in range(d.GetPointData().GetNumberOfArrays())}
                arrays_seen |= arrays
                missing = expect.get(name, set()) - arrays
                if missing:
                    problems.append(f"{reader} t={t} {name}: arrays {sorted(missing)} missing (has {sorted(arrays)})")
        if reader == "Xdmf3ReaderS":  # grids as unnamed pieces of one dataset: every array on some piece
            wanted = set().union(*expect.values()) if expect else set()
            if not arrays_seen >= wanted:
                problems.append(f"{reader}: arrays {sorted(wanted - arrays_seen)} not read")
        elif not seen >= set(expect):
            problems.append(f"{reader}: grids {sorted(set(expect) - seen)} not read (read {sorted(seen)})")
        simple.Delete(r)
        report.append(f"{reader}: {len(got)} time steps, grids {sorted(seen)}")
    vtkOutputWindow.SetInstance(console)
    errors = [l for l in log.GetOutput().splitlines() if re.search(r"ERROR|Error|Warning|WARNING", l)]
    errors += [l for l in captured() if re.search(r"ERROR|Error|Warning|WARNING", l)]
    for line in report:
        print(line)
    problems += [f"reader message: {l}" for l in errors]
    for p in problems:
        print("paraview_check:", p)
    print(f"paraview_check: {index}: {len(times)} time steps, grids {sorted(expect)}: "
          + ("ok" if not problems else f"{len(problems)} problems"))
    return 1 if problems else 0


# The xdmf2 library prints its errors ("XDMF Error in ... XdmfGrid.cxx") to
# the process's own stdout/stderr, past VTK: both descriptors go to a file
# while the readers run.
_sink = tempfile.TemporaryFile(mode="w+")
_saved = []


def capture():
    sys.stdout.flush(), sys.stderr.flush()
    for fd in (1, 2):
        _saved.append(os.dup(fd))
        os.dup2(_sink.fileno(), fd)


def captured():
    """Restores stdout and stderr; the lines written to them meanwhile."""
    sys.stdout.flush(), sys.stderr.flush()
    for fd, saved in zip((1, 2), _saved):
        os.dup2(saved, fd)
        os.close(saved)
    _saved.clear()
    _sink.seek(0)
    return _sink.read().splitlines()


if __name__ == "__main__":
    console = vtkOutputWindow.GetInstance()
    capture()
    try:
        code = main()
    finally:
        vtkOutputWindow.SetInstance(console)  # a traceback shows
        if _saved:
            sys.stderr.write("\n".join(captured()) + "\n")
    sys.exit(code)
