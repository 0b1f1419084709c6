"""sim.log_elastic: every configuration one row on the point timeline, read back as logged."""

import numpy as np


def test_log_elastic_rows_read_back(tmp_path):
    import rerun as rr
    from rerun.chunk import RrdReader

    from sim import log_elastic, open_recording

    rr.set_strict_mode(True)
    rng = np.random.default_rng(4)
    n, k = 4, 5
    shapes, unloaded = rng.normal(size=(n, 3, k, 3)), rng.normal(size=(n, 3, k, 3))
    tips, sag = rng.normal(size=(n, 3)), rng.normal(size=(n, 3)) * 1e-6
    path = tmp_path / "e.rrd"
    rec = open_recording(path, None, "test")
    with rec:
        root = log_elastic(rec, shapes, unloaded, tips, sag, 1000.0, labels=[f"p{i}" for i in range(n)])
    rows = {}
    for chunk in RrdReader(str(path)).store().stream().filter(content="/**"):
        rb = chunk.to_record_batch()
        if "point" not in rb.schema.names:
            continue
        for i, p in enumerate(rb.column("point").to_pylist()):
            for name in rb.schema.names:
                if ":" in name:
                    rows[(str(chunk.entity_path), p, name)] = rb.column(name)[i].as_py()
    f32 = lambda a: np.asarray(a, np.float32).tolist()  # noqa: E731
    for p in range(1, n + 1):
        assert rows[(f"/{root}/legs", p, "LineStrips3D:strips")] == f32(shapes[p - 1])
        assert rows[(f"/{root}/legs_unloaded", p, "LineStrips3D:strips")] == f32(unloaded[p - 1])
        assert rows[(f"/{root}/legs", p, "LineStrips3D:radii")] == f32([0.002])
        assert rows[(f"/{root}/legs_unloaded", p, "LineStrips3D:radii")] == f32([0.001])
        assert len(rows[(f"/{root}/legs", p, "LineStrips3D:colors")]) == 3
        assert rows[(f"/{root}/sag", p, "Arrows3D:origins")] == f32([tips[p - 1]])
        assert rows[(f"/{root}/sag", p, "Arrows3D:vectors")] == f32([1000.0 * sag[p - 1]])
        assert rows[(f"/{root}/sag", p, "Arrows3D:labels")] == [f"p{p - 1}"]
        assert rows[(f"/{root}/tip", p, "Points3D:positions")] == f32([tips[p - 1] + 1000.0 * sag[p - 1]])
        assert rows[("/elastic/sag_z_m", p, "Scalars:scalars")] == [sag[p - 1, 2]]
