"""Episode animations: frames drawn from arrays, recorded from a rollout, written as GIF."""
import numpy as np
from PIL import Image

from sfda_ros.core.animation import (EpisodeRecorder, PALETTE, render_frame, save_gif, WALL)
from sfda_ros.core.baselines import make_scripted_policy
from sfda_ros.core.config import GameConfig
from sfda_ros.core.dc import named_dc
from sfda_ros.core.rollout import run_episodes
from sfda_ros.core.world import load_world
from sfda_ros.training.evaluate import main as evaluate_main


def pixel(image, cell, px=8):
    """RGB at the centre of cell (x, y) of a frame (row 0 at the top)."""
    x, y = cell
    return image[image.shape[0] - 1 - (y * px + px // 2), x * px + px // 2].tolist()


def test_a_frame_puts_walls_agents_and_objects_on_their_cells_with_y_up():
    walls = np.zeros((6, 4), bool)
    walls[0, :] = True
    objects = np.zeros((6, 4), bool)
    objects[4, 3] = True
    dcs = np.stack([np.ones((6, 4), bool), named_dc('upper', (6, 4))])
    image = render_frame(walls, objects, np.array([[2, 0], [5, 3]]), dcs,
                         goals=np.array([[3, 0], [-1, -1]]))
    assert image.shape == (4 * 8, 6 * 8, 3) and image.dtype == np.uint8
    assert pixel(image, (0, 1)) == WALL.tolist()
    assert pixel(image, (2, 0)) == PALETTE[0].tolist()        # agent 0, bottom row
    assert pixel(image, (5, 3)) == PALETTE[1].tolist()        # agent 1, top row
    assert pixel(image, (3, 0)) == PALETTE[0].tolist()        # agent 0's goal
    assert pixel(image, (4, 3))[0] > 200                      # the object (amber)
    upper, lower = pixel(image, (1, 3)), pixel(image, (1, 0))
    assert upper != lower                                     # agent 1's DC is tinted ...
    assert lower == [250, 250, 250]                           # ... the entire DC is not


def test_a_recorded_rollout_has_one_frame_per_state_and_writes_a_gif(tmp_path):
    world = load_world('central_room')
    config = GameConfig(n_agents=2, n_objects=20, episode_steps=12)
    dcs = np.stack([named_dc('entire', world.shape), named_dc('lower', world.shape)])
    policy = make_scripted_policy('greedy', seed=0)
    recorder = EpisodeRecorder(episodes=1)
    stats = run_episodes(world, config, dcs, lambda g: policy.act(
        g.walls, g.objects, g.positions, g.dcs, g.adcs), episodes=3, n_envs=1,
        recorder=recorder)
    assert len(recorder.recorded) == 1                        # the first episode only
    frames = recorder.recorded[0]
    assert len(frames) == 13 and stats.team_objects.shape == (3,)
    path = save_gif(frames, str(tmp_path / 'gifs' / 'ep.gif'))
    with Image.open(path) as gif:
        assert gif.n_frames == 13 and gif.size == (world.shape[0] * 8, world.shape[1] * 8)


def test_evaluate_writes_one_gif_per_case_and_refuses_an_unwritable_folder(tmp_path, capsys):
    out = tmp_path / 'gifs'
    assert evaluate_main(['--policy', 'local_adc_greedy', '--scenario', 'exp2', '--episodes',
                          '1', '--gif', str(out), '--gif-steps', '5']) == 0
    with Image.open(out / 'exp2_exp2.gif') as gif:
        assert gif.n_frames == 5
    assert evaluate_main(['--policy', 'greedy', '--scenario', 'three_quadrants', '--episodes',
                          '1', '--gif', str(out), '--gif-steps', '2', '--gif-cases', '2']) == 0
    assert sorted(p.name for p in out.iterdir()) == [
        'exp2_exp2.gif', 'three_quadrants_open0_free0.gif', 'three_quadrants_open0_free1.gif']
    blocked = tmp_path / 'file'
    blocked.write_text('')
    capsys.readouterr()
    assert evaluate_main(['--policy', 'greedy', '--scenario', 'exp2', '--episodes', '1',
                          '--gif', str(blocked / 'gifs')]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and 'cannot be written' in err[0]
