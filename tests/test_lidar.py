import numpy as np
import pytest
import torch

from livehps.body import BodyModel
from livehps.lidar.raycast import GROUND, HUMAN, STATIC, MeshInstance, cast_rays, ground_quad
from livehps.lidar.sensor import available_sensors, load_sensor
from livehps.scene.objects import primitive


@pytest.fixture(scope="module")
def body32() -> BodyModel:
    return BodyModel()


def standing_body(body: BodyModel, distance: float) -> np.ndarray:
    """World vertices of a standing body (arms lowered), feet on z = 0, facing the sensor at the origin."""
    from scipy.spatial.transform import Rotation

    pose = torch.zeros(1, 24, 3)
    # canonical (Y up, face +Z) -> Z up facing -X (towards a sensor at the origin looking along +X)
    root = Rotation.from_euler("z", -90, degrees=True) * Rotation.from_euler("x", 90, degrees=True)
    pose[0, 0] = torch.as_tensor(root.as_rotvec(), dtype=torch.float32)
    pose[0, 16, 2], pose[0, 17, 2] = -1.2, 1.2
    with torch.no_grad():
        vertices = body(pose).vertices[0].double().numpy()
    vertices[:, 2] -= vertices[:, 2].min()
    vertices[:, :2] += np.array([distance, 0.0]) - vertices[:, :2].mean(0)
    return vertices


def scan(sensor_name: str, meshes: list[MeshInstance], rng=None, window=(-0.3, 0.3)):
    sensor = load_sensor(sensor_name)
    directions, _ = sensor.ray_directions(window)
    origin = np.array([0.0, 0.0, sensor.mounting_height_m])
    return cast_rays(meshes, origin, directions, sensor.max_range_m, sensor.range_noise_m, sensor.dropout, rng)


def test_shipped_sensors_load_with_documented_patterns():
    assert set(available_sensors()) >= {"os1-64", "os1-128", "vlp-16", "hdl-64", "livox-avia"}
    vlp = load_sensor("vlp-16")
    assert np.allclose(np.degrees(vlp.elevations), np.arange(-15, 16, 2))
    os1 = load_sensor("os1-128")
    directions, times = os1.ray_directions()
    assert directions.shape == (128 * 2048, 3) and np.allclose(np.linalg.norm(directions, axis=1), 1)
    assert times.max() < 1 / os1.rate_hz
    hdl = load_sensor("hdl-64")
    assert len(hdl.elevations) == 64 and np.degrees(hdl.elevations).min() == pytest.approx(-24.33, abs=0.01)
    livox = load_sensor("livox-avia")
    first, _ = livox.ray_directions(frame_index=0)
    second, _ = livox.ray_directions(frame_index=1)
    assert len(first) == 24000 and not np.allclose(first, second)  # non-repetitive
    azimuth = np.degrees(np.arctan2(first[:, 1], first[:, 0]))
    assert np.abs(azimuth).max() <= 70.4 / 2 + 1e-6
    with pytest.raises(ValueError, match="no such sensor"):
        load_sensor("os9-512")


def test_azimuth_window_keeps_only_its_rays():
    directions, _ = load_sensor("os1-128").ray_directions((3.0, -3.0))  # wraps past pi
    azimuth = np.arctan2(directions[:, 1], directions[:, 0])
    assert len(directions) > 0 and (np.abs(azimuth) >= 3.0 - 1e-9).all()


def test_every_hit_lies_on_a_mesh_surface(body32):
    import open3d as o3d

    vertices = standing_body(body32, 8.0)
    faces = body32.faces.numpy()
    box = primitive("box", np.random.default_rng(0))
    box_vertices = box.vertices + np.array([7.0, 0.6, 0.0])
    result = scan("os1-128", [MeshInstance(vertices, faces, HUMAN, 0), MeshInstance(box_vertices, box.faces, STATIC, 1),
                              ground_quad(np.array([8.0, 0.0]))])  # fmt: skip
    assert len(result.points) > 500
    scene = o3d.t.geometry.RaycastingScene()
    for v, f in ((vertices, faces), (box_vertices, box.faces)):
        scene.add_triangles(o3d.core.Tensor(v.astype(np.float32)), o3d.core.Tensor(f.astype(np.uint32)))
    off_ground = result.labels != GROUND
    distance = scene.compute_distance(o3d.core.Tensor(result.clean_points[off_ground].astype(np.float32))).numpy()
    assert distance.max() < 1e-3
    assert np.abs(result.clean_points[~off_ground, 2]).max() < 1e-4  # ground hits on z = 0


def test_labels_on_a_box_in_front_of_a_standing_body(body32):
    vertices = standing_body(body32, 10.0)
    box_vertices = primitive("wall", np.random.default_rng(1)).vertices
    box_vertices = box_vertices / np.ptp(box_vertices, axis=0) * np.array([0.2, 1.5, 0.8])  # 0.8 m tall screen
    box_vertices += np.array([9.0, 0.0, 0.0]) - np.array([*box_vertices[:, :2].mean(0), 0.0])
    faces = primitive("wall", np.random.default_rng(1)).faces
    meshes = [MeshInstance(vertices, body32.faces.numpy(), HUMAN, 0), MeshInstance(box_vertices, faces, STATIC, 7)]
    result = scan("os1-128", meshes + [ground_quad(np.array([9.0, 0.0]))])
    human, static = result.labels == HUMAN, result.labels == STATIC
    assert human.sum() > 50 and static.sum() > 50
    assert (result.instances[static] == 7).all()
    assert np.abs(result.clean_points[static, 0] - 9.0).max() < 0.11  # on the screen's faces
    assert result.clean_points[human, 2].min() > 0.8 - 0.05  # the screen hides the legs from the sensor
    assert np.abs(result.clean_points[human, 0] - 10.0).max() < 0.4


def test_points_on_a_person_at_10m_os1_128(body32):
    """~210 at 10 m for OS1-128 x 2048 with 45-degree uniform beams (REFERENCE section 7)."""
    vertices = standing_body(body32, 10.0)
    result = scan("os1-128", [MeshInstance(vertices, body32.faces.numpy(), HUMAN, 0)])
    count = int((result.labels == HUMAN).sum())
    assert 150 <= count <= 300, count
    far = scan("os1-128", [MeshInstance(standing_body(body32, 20.0), body32.faces.numpy(), HUMAN, 0)])
    assert (far.labels == HUMAN).sum() < count / 2.5  # falls roughly with distance squared


def test_range_noise_and_dropout(body32):
    vertices = standing_body(body32, 10.0)
    meshes = [MeshInstance(vertices, body32.faces.numpy(), HUMAN, 0)]
    rng = np.random.default_rng(0)
    result = scan("os1-128", meshes, rng)
    error = np.linalg.norm(result.points - result.clean_points, axis=1)
    assert 0.004 < error.std() < 0.02  # sigma 1 cm along the ray
    clean = scan("os1-128", meshes)
    assert len(result.points) < len(clean.points)  # 2 % dropout


def test_shapenet_directory_loader(tmp_path):
    import trimesh

    from livehps.scene.objects import sample_object, shapenet_mesh, shapenet_models

    for synset, model in (("03001627", "chair1"), ("04379243", "table1")):
        folder = tmp_path / synset / model / "models"
        folder.mkdir(parents=True)
        trimesh.creation.box([0.5, 1.0, 0.3]).export(folder / "model_normalized.obj")  # Y (1.0) is up in ShapeNet
    models = shapenet_models(tmp_path)
    assert len(models) == 2
    mesh = shapenet_mesh(models, np.random.default_rng(0))
    extent = np.ptp(mesh.vertices, axis=0)
    assert extent.argmax() == 2 and mesh.vertices[:, 2].min() == pytest.approx(0.0)  # turned Z up, on the ground
    assert 0.4 <= extent.max() <= 1.6
    assert sample_object({"shapenet": 1.0}, np.random.default_rng(1), models).name.startswith("shapenet:")
    with pytest.raises(ValueError, match="no ShapeNet models"):
        shapenet_models(tmp_path / "03001627" / "chair1")


def test_motion_during_the_sweep(body32):
    from livehps.config import from_dict
    from livehps.motion.procedural import locomotion
    from livehps.scene.config import SynthConfig
    from livehps.synth.compose import generate_sequence

    clips = [locomotion(2, body32, seconds=4, gait="run")]
    base = {"frames_per_sequence": 6, "distance_m": [6.0, 7.0], "static": {"count": [0, 0]}}
    still = generate_sequence(from_dict(SynthConfig, base), load_sensor("os1-128"), body32, clips, (1, 0, 0))
    swept = generate_sequence(from_dict(SynthConfig, base | {"sweep_substeps": 4}), load_sensor("os1-128"), body32,
                              clips, (1, 0, 0))  # fmt: skip
    assert np.array_equal(still["joints"], swept["joints"])  # same motion and scene
    human = swept["raw_labels"] == HUMAN
    assert human.sum() > 100
    assert not np.array_equal(still["raw_points"], swept["raw_points"])  # the runner moved during the sweep
    # hits stay on the body between this frame and the next: within a running step of the pelvis
    pelvis = np.repeat(swept["joints"][:, 0], swept["n_points"], axis=0)
    assert np.linalg.norm((swept["raw_points"][human] - pelvis[human])[:, :2], axis=1).max() < 1.3
