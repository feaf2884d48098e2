"""``cobot evaluate``'s learning-curve input: SB3 and BenchMARL progress files read by name
(:func:`baselines.train.records.read_progress`)."""

import math

from baselines.evaluate.figures import learning_points


def test_sb3_progress_rows_by_name_and_rows_without_episodes_skipped(tmp_path):
    path = tmp_path / "p.csv"
    path.write_text("timesteps,return,length,success,episodes,step_reward,wall_seconds,arrived\n"
                    "2048,1.5,300,0.5,2,0.01,3.0,0.5\n"
                    "4096,,,,0,0.02,6.0,\n"
                    "6144,2.5,200,1,4,0.03,9.0,1\n")
    assert learning_points(path).tolist() == [[2048, 1.5, 0.5], [6144, 2.5, 1.0]]


def test_benchmarl_progress_env_steps_to_robot_steps_and_no_return(tmp_path):
    path = tmp_path / "p.csv"
    path.write_text("frames,wall_seconds,episodes,success_rate,collision_episode_rate,"
                    "mean_step_reward\n"
                    "4000,20.5,3,0.25,0.0,0.01\n"
                    "8000,41.0,0,,,0.02\n"
                    "12000,60.2,2,1.0,0.0,0.03\n")
    data = learning_points(path, robots=2)
    assert data[:, 0].tolist() == [8000, 24000]  # env steps x 2 robots, not wall seconds
    assert data[:, 2].tolist() == [0.25, 1.0]
    assert all(math.isnan(v) for v in data[:, 1])


def test_progress_files_without_a_header_are_read_by_position(tmp_path):
    path = tmp_path / "p.csv"  # the shipped approach / navigation-1 files predate the header
    path.write_text("2136,-5.5,267,0\n2176,-5.2,272,1\n")
    assert learning_points(path).tolist() == [[2136, -5.5, 0.0], [2176, -5.2, 1.0]]
