"""``--json`` of big results: numbers formatted by the C kernel, streamed (issue 12 item 3)."""

import numpy as np
import pytest

from rfob_cli.synthesis.sweep import env_range, sweep


def test_streamed_sweep_document_is_the_plain_serialisation():
    """write_document with the C number formatter writes the same bytes as without it, and the
    document parses to the values of the non-streamed serialisation (dumps of the whole document)."""
    import io
    import json

    import rfob_cli
    from rfob_cli.io.document import STREAM_MIN_SIZE, document, dumps, write_document

    v = env_range(10.0, 1e6, STREAM_MIN_SIZE + 1000)
    r = sweep("stiff-damping", v, objective="paper", velocity_filter=False)
    streamed, plain = io.StringIO(), io.StringIO()
    doc = document("sweep", ok=True, result=r, defer_arrays=True)
    write_document(doc, streamed, format_rows=rfob_cli.json_number_rows)
    write_document(doc, plain)
    assert streamed.getvalue() == plain.getvalue()
    whole = json.loads(dumps(document("sweep", ok=True, result=r)))
    assert json.loads(streamed.getvalue()) == whole


def test_json_number_rows_is_json_dumps():
    """Every kind of double (random bit patterns: subnormals, non-finite, huge and tiny; decades,
    their neighbours, short decimals) is written as json.dumps writes it (repr; NaN and inf as null)."""
    import json

    from rfob_cli.simulation.kernel import json_number_rows, kernel_available

    if not kernel_available():
        pytest.skip("the C kernel is not built")
    rng = np.random.default_rng(12)
    decades = 10.0 ** np.arange(-30, 31)
    x = np.concatenate([
        np.frombuffer(rng.bytes(8 * 100_000), dtype=np.float64),
        10.0 ** rng.uniform(-30, 30, 100_000) * rng.choice([-1.0, 1.0], 100_000),
        np.round(rng.uniform(-1e4, 1e4, 20_000), 3), decades, np.nextafter(decades, 0), np.nextafter(decades, 2 * decades),
        2.0 ** np.arange(-1074, 1024), np.nextafter(2.0 ** np.arange(-1073, 1024), 0),
        [0.0, -0.0, np.nan, np.inf, -np.inf, 5e-324, 1.7976931348623157e308, 1e16, 9999999999999998.0, 1e-5, 1e-4],
    ])
    expected = json.dumps(x.tolist(), allow_nan=True)[1:-1]
    expected = expected.replace("-Infinity", "null").replace("Infinity", "null").replace("NaN", "null")
    assert json_number_rows(x.reshape(-1, 1), ["", ""]) == expected
    rows = rng.lognormal(size=(500, 3, 2))
    template = "[[{}, {}], [{}, {}], [{}, {}]]"
    items = iter(json.dumps(rows.reshape(-1).tolist())[1:-1].split(", "))
    assert json_number_rows(rows.reshape(500, 6), template.split("{}")) == ", ".join(map(template.format, *[items] * 6))


def test_arrays_of_many_chunks_are_formatted_in_order_by_two_threads():
    """Arrays over several stream chunks are formatted two chunks ahead on a pool: the same bytes as
    the plain writer, a formatter's exception reaches the caller and no thread is left behind."""
    import io
    import threading

    import rfob_cli
    from rfob_cli.io import document as dm

    rng = np.random.default_rng(3)
    n = 3 * dm._STREAM_CHUNK + 1234
    result = {"x": rng.lognormal(size=n) * np.where(np.arange(n) % 97, 1.0, np.nan),
              "poles": (rng.normal(size=(n, 3)) + 1j * rng.normal(size=(n, 3))), "k": np.arange(n)}
    doc = dm.document("sweep", ok=True, result=result, defer_arrays=True)
    before = threading.active_count()
    fast, plain = io.StringIO(), io.StringIO()
    dm.write_document(doc, fast, format_rows=rfob_cli.json_number_rows)
    dm.write_document(doc, plain)
    assert fast.getvalue() == plain.getvalue()
    calls = []

    def failing(values, pieces):  # the third chunk fails; None (json.dumps) for the first
        calls.append(values.shape)
        if len(calls) == 3:
            raise RuntimeError("formatter failed")
        return None if len(calls) == 1 else rfob_cli.json_number_rows(values, pieces)

    with pytest.raises(RuntimeError, match="formatter failed"):
        dm.write_document(doc, io.StringIO(), format_rows=failing)
    assert threading.active_count() == before
