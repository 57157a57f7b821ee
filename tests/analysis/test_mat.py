"""`rigctl analyze --mat` as a user runs it, the .mat read back with scipy and compared with
the run file decoded by Foxglove's ROS 2 decoder (mcap-ros2-support), which shares no code with
rigctl's reader: the raw channels under the export names, the conditioned ones apart, units."""

from __future__ import annotations

import numpy as np
import pytest
from mcap.reader import make_reader
from scipy.io import loadmat

from tests.conftest import ROOT, run_cli

RUN = ROOT / "sample_runs" / "20261216T190120Z-damping-short.mcap"


@pytest.fixture(scope="module")
def mat(tmp_path_factory):
    out = tmp_path_factory.mktemp("mat") / "out"
    # no figures: the .mat is what is checked (the batch tests draw this run's figures)
    result = run_cli("analyze", RUN, "--out", out, "--no-model", "--mat", "--no-figures")
    assert result.returncode == 0, result.stderr
    return loadmat(out / "analysis.mat", squeeze_me=True, struct_as_record=False)


@pytest.fixture(scope="module")
def decoded():
    from mcap_ros2.decoder import DecoderFactory

    with open(RUN, "rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        values = [v for _, _, _, v in reader.iter_decoded_messages(topics=["/rig/samples"])]
    return {
        name: np.array([getattr(v, name) for v in values])
        for name in ("daq_time_ns", "force", "p_strut", "valve1", "valve2")
    }


def test_samples_are_the_channels_as_recorded(mat, decoded):
    samples = mat["samples"]
    np.testing.assert_array_equal(samples.daq_time_ns, decoded["daq_time_ns"])
    # bit for bit what the file holds: no delay alignment, no clipping
    np.testing.assert_array_equal(samples.force, decoded["force"])
    np.testing.assert_array_equal(samples.p_strut, decoded["p_strut"])
    # the MCAP's valve1 is the coil command, and so is the .mat's
    np.testing.assert_array_equal(samples.valve1, decoded["valve1"])
    np.testing.assert_array_equal(samples.valve2, decoded["valve2"])


def test_conditioned_channels_are_apart_and_named_for_what_they_are(mat, decoded):
    conditioned = mat["conditioned"]
    assert len(conditioned.force) == len(decoded["force"])
    # advanced by the load cell filter's group delay: not the recorded values
    assert not np.array_equal(conditioned.force, decoded["force"], equal_nan=True)
    # valve 1 normally open (connected when not energised), valve 2 normally closed
    np.testing.assert_array_equal(conditioned.acc1_connected, decoded["valve1"] == 0)
    np.testing.assert_array_equal(conditioned.acc2_connected, decoded["valve2"] != 0)
    np.testing.assert_array_equal(conditioned.valve1, decoded["valve1"])
    assert len(conditioned.velocity) == len(decoded["force"])
    about = mat["about"]
    assert "as recorded" in about.samples and "group delay" in about.conditioned


def test_findings_times_are_numbers(mat):
    findings = mat["findings"]
    t = np.atleast_1d(findings.t_s)
    assert t.dtype.kind == "f"  # NaN where a finding has no time, never the text 'None'
    assert np.isnan(t).any()
    assert all(isinstance(m, str) and m for m in np.atleast_1d(findings.message))


def test_every_struct_has_its_units(mat):
    units = mat["units"]
    assert units.samples.force == "N" and units.samples.p_strut == "Pa"
    assert units.samples.daq_time_ns == "ns" and units.samples.t_s == "s"
    assert np.size(units.samples.valve1) == 0  # '' (a code): MATLAB's empty char
    assert units.conditioned.velocity == "m/s" and units.conditioned.force == "N"
    assert units.fv.force_N == "N" and units.fv.velocity_m_s == "m/s"
    assert units.findings.t_s == "s"
    for name in mat["about"]._fieldnames:
        assert name in ("samples", "conditioned", "tables", "units")


def test_the_help_says_what_the_file_holds():
    result = run_cli("analyze", "--help")
    text = " ".join(result.stdout.split())
    assert "as recorded" in text and "not delay-aligned" in text
