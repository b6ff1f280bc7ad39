import numpy as np
import torch

from livehps.preprocess import normalise_frame, sample_indices, trajectory, translation_offset, velocities


def test_fps_covers_the_cloud_better_than_random():
    rng = np.random.default_rng(0)
    cloud = np.concatenate(
        [rng.normal(0, 0.05, (4000, 3)), rng.normal([1.0, 0, 0], 0.05, (100, 3))]
    )  # a dense and a sparse blob
    indices = sample_indices(cloud, 256)
    assert indices.shape == (256,) and len(np.unique(indices)) == 256
    assert np.array_equal(indices, sample_indices(cloud, 256))  # deterministic (start index 0)
    sampled = cloud[indices]
    # coverage: every point of the cloud lies close to some sample (FPS), far closer than random picks
    fps_cover = np.linalg.norm(cloud[:, None] - sampled[None], axis=-1).min(1).max()
    random_cover = (
        np.linalg.norm(cloud[:, None] - cloud[rng.choice(len(cloud), 256, replace=False)][None], axis=-1).min(1).max()
    )
    assert fps_cover < 0.6 * random_cover
    assert (sampled[:, 0] > 0.5).sum() >= 10  # the sparse blob is not ignored


def test_few_and_no_points():
    few = np.arange(30, dtype=np.float64).reshape(10, 3)
    indices = sample_indices(few, 256)
    assert indices.shape == (256,) and np.array_equal(indices[:20], np.r_[np.arange(10), np.arange(10)])
    centred, loc, valid = normalise_frame(few)
    assert valid and np.allclose(centred.mean(0), 0) and np.allclose(centred + loc, few[indices])
    centred, loc, valid = normalise_frame(np.zeros((0, 3)))
    assert not valid and not centred.any() and not loc.any() and centred.shape == (256, 3)
    one, one_loc, one_valid = normalise_frame(np.array([[1.0, 2.0, 3.0]]))
    assert one_valid and not one.any() and np.allclose(one_loc, [1, 2, 3])


def test_trajectory_offset_and_velocity_definitions():
    loc = torch.tensor([[[1.0, 0, 0], [2.0, 0, 0], [4.0, 1, 0]]])  # (B, T, 3)
    assert torch.equal(trajectory(loc, time_axis=1)[0, :, 0], torch.tensor([0.0, 1.0, 3.0]))
    assert np.array_equal(trajectory(loc[0].numpy()), trajectory(loc, time_axis=1)[0].numpy())
    assert torch.equal(translation_offset(loc, loc - 0.5), torch.full_like(loc, 0.5))
    assert torch.equal(velocities(loc[0])[:, 0], torch.tensor([1.0, 2.0]))
