"""The one reader of the three measured tables (analysis/theory/measured_table.py): the values each loader
returns are bit for bit those of a plain parse of the shipped file, and a bad cell of any table is refused
in one line naming the file, the line and the column."""

import numpy as np
import pytest

from granlmp.analysis.theory import cooling_measured, eos_measured, measured_table, transport_measured
from granlmp.errors import InputError

LOADERS = {"eos": eos_measured, "conductivity": transport_measured, "cooling": cooling_measured}


def _plain(path, names):
    """The old loaders' parse, written out: float() of each cell, rows sorted by area fraction."""
    lines = [line for line in path.read_text().splitlines() if line.strip() and not line.startswith("#")]
    head = lines[0].split(",")
    rows = [line.split(",") for line in lines[1:]]
    cols = {n: np.array([float(r[head.index(n)]) for r in rows]) for n in names}
    order = np.argsort(cols["area_fraction"])
    return {n: v[order] for n, v in cols.items()}


@pytest.mark.parametrize("table", sorted(LOADERS))
def test_each_loader_returns_the_shipped_values_bit_for_bit(table):
    mod = LOADERS[table]
    got = mod.read_table()
    names = [c.name for c in (mod.CHECKED if table != "conductivity" else transport_measured._COLUMNS)]
    expected = _plain(mod.TABLE, names)
    for name in names:
        value = got.columns[name] if table == "cooling" else getattr(got, name)
        assert value.dtype == np.float64 and value.tobytes() == expected[name].tobytes(), name
    text = mod.TABLE.read_text().splitlines()
    assert got.provenance == tuple(line[2:] for line in text if line.startswith("#"))


def _write(path, rows, head=("area_fraction", "value_err", "seeds")):
    path.write_text("# made by: a test\n" + ",".join(head) + "\n" + "\n".join(",".join(r) for r in rows) + "\n")
    return path


COLUMNS = (measured_table.Column("area_fraction", 0.0, 0.9, low_open=True, high_open=True),
           measured_table.positive("value_err"), measured_table.Column("seeds", 2, integer=True))


@pytest.mark.parametrize("cell, message", [
    ("nan", r"line 4, column value_err: nan is not a finite number"),
    ("inf", r"line 4, column value_err: inf is not a finite number"),
    ("0.0", r"line 4, column value_err: 0.0; allowed > 0"),
    ("x1", r"line 4, column value_err: 'x1' is not a number"),
])
def test_a_bad_cell_is_refused_in_one_line_naming_file_line_and_column(tmp_path, cell, message):
    path = _write(tmp_path / "t.csv", [("0.1", "0.5", "4"), ("0.2", cell, "4")])
    with pytest.raises(InputError, match=message) as err:
        measured_table.read(path, COLUMNS, "test", "nothing")
    assert "\n" not in str(err.value) and str(err.value).startswith(str(path))


@pytest.mark.parametrize("rows, head, message", [
    ([("0.1", "0.5", "4"), ("0.9", "0.5", "4")], None, r"line 4, column area_fraction: 0.9; allowed \(0, 0.9\)"),
    ([("0.1", "0.5", "4"), ("0.2", "0.5", "2.5")], None, r"column seeds: 2.5; allowed an integer >= 2"),
    ([("0.1", "0.5", "4"), ("0.1", "0.6", "4")], None, r"column area_fraction: 0.1 appears twice"),
    ([("0.1", "0.5", "4"), ("0.2", "0.5", "4", "1")], None, r"line 4: 4 cells; allowed 3"),
    ([("0.1", "0.5", "4")], None, r"1 rows; allowed >= 2"),
    ([("0.1", "0.5", "4"), ("0.2", "0.5", "4")], ("area_fraction", "err", "seeds"), r"not a test table"),
])
def test_a_malformed_table_is_refused_in_one_line(tmp_path, rows, head, message):
    path = _write(tmp_path / "t.csv", rows, head or ("area_fraction", "value_err", "seeds"))
    with pytest.raises(InputError, match=message) as err:
        measured_table.read(path, COLUMNS, "test", "nothing")
    assert "\n" not in str(err.value)


def test_rows_come_back_sorted_with_the_provenance_and_a_missing_file_names_its_maker(tmp_path):
    path = _write(tmp_path / "t.csv", [("0.3", "0.5", "4"), ("0.1", "0.25", "2")])
    t = measured_table.read(path, COLUMNS, "test", "nothing")
    assert list(t.columns["area_fraction"]) == [0.1, 0.3] and list(t.columns["value_err"]) == [0.25, 0.5]
    assert t.provenance == ("made by: a test",)
    with pytest.raises(InputError, match="no test table; make it with python -m maker"):
        measured_table.read(tmp_path / "none.csv", COLUMNS, "test", "python -m maker")


def test_the_eos_loader_now_checks_every_value_it_reads(tmp_path):
    """Before the shared reader the EOS loader parsed its seven columns unchecked: a Z <= 1 (chi <= 0,
    which the virial theorem of hard disks forbids) or a converged flag other than 0/1 is now refused."""
    text = eos_measured.TABLE.read_text().splitlines()
    head = next(k for k, line in enumerate(text) if line.startswith("area_fraction,"))
    for column, value, message in (("compressibility", "0.9", r"allowed > 1"),
                                   ("converged", "2", r"allowed an integer in \[0, 1\]"),
                                   ("contact_value_err", "-0.1", r"allowed > 0")):
        cells = text[head + 1].split(",")
        cells[text[head].split(",").index(column)] = value
        path = tmp_path / f"{column}.csv"
        path.write_text("\n".join(text[:head + 1] + [",".join(cells)] + text[head + 2:]) + "\n")
        with pytest.raises(InputError, match=f"line {head + 2}, column {column}: .*{message}"):
            eos_measured.read_table(path)
