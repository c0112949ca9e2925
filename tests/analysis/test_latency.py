"""Fusion latency from a recording (fgddf_ros.analysis.latency): from the sender's processing time,
recorded in its estimates, to the recipient's ack; the clock offsets of the settings removed."""
from types import SimpleNamespace

import numpy as np

from fgddf_ros.analysis.latency import fusion_latencies
from fgddf_ros.runtime.node_settings import NodeSettings
from fgddf_ros.runtime.records import Ack, EstimateRecord

DT, T0 = 0.1, 1.8e9


def _settings(robot, peer, clock_offset):
    return NodeSettings(robot=robot, scenario_name="two", dt=DT, neighbours=(peer,), rule="hs_cf",
                        conservative="none", cf_fallback="ici", success_prob=1.0, start_time=T0, latency=0.03,
                        clock_offset=clock_offset)


def _bag(processed):
    settings = {"robot1": _settings("robot1", "robot2", 0.02), "robot2": _settings("robot2", "robot1", -0.01)}
    est = [EstimateRecord(robot="robot1", step=k, stamp=T0 + k * DT, rule="hs_cf", variables=(), dims=(),
                          processed=processed(k)) for k in range(1, 6)]
    # robot2 fuses robot1's step-k message at true time T0 + k dt + 0.012 + 0.001 k; it reads -0.01 of it
    acks = [Ack("robot2", "robot1", k, k, True, "", T0 + k * DT + 0.012 + 0.001 * k - 0.01) for k in range(1, 6)]
    acks.append(Ack("robot2", "robot1", 6, 6, False, "late", T0 + 0.7))     # not fused: no latency
    return SimpleNamespace(settings=settings, acks={("robot2", "robot1"): acks},
                           estimates={"robot1": est[:3]}, local_estimates={"robot1": est[3:]})


def test_latency_runs_from_the_recorded_processing_time_in_true_time():
    # robot1 processed step k at true time T0 + k dt + 0.004 (early); its clock reads +0.02 of it
    lat = fusion_latencies(_bag(lambda k: T0 + k * DT + 0.004 + 0.02), DT)["robot1->robot2"]
    np.testing.assert_allclose(lat, [0.012 + 0.001 * k - 0.004 for k in range(1, 6)], atol=1e-6)


def test_without_processing_times_the_send_is_taken_at_the_latest_processing_time():
    lat = fusion_latencies(_bag(lambda k: None), DT)["robot1->robot2"]
    # scheduled send at T0 + k dt + 0.03 on robot1's clock = true T0 + k dt + 0.01
    np.testing.assert_allclose(lat, [0.012 + 0.001 * k - 0.01 for k in range(1, 6)], atol=1e-6)
