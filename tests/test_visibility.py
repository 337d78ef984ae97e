"""Map points the frames between their observers should have seen (rspose.sfm.visibility)."""

import numpy as np
from scipy.spatial.transform import Rotation

from rspose.sfm.triangulation import Triangulated
from rspose.sfm.visibility import phantoms, unseen_views, without_points

F, W, H = 500.0, 640, 480
RULE = {"radius_px": 4.0, "max_desc_dist": 0.5}


def _projector(Rs, ts):
    def project(k, X):
        Xc = X @ Rs[k].T + ts[k]
        return F * Xc[:, :2] / Xc[:, 2:] + [W / 2, H / 2], Xc[:, 2]
    return project


def _street(R: np.ndarray, n_frames: int, step: float):
    """Map frames driving along the image x axis (a camera looking sideways), ``step`` m apart."""
    centres = np.array([k * step * R[0] for k in range(n_frames)])
    return np.repeat(R[None], n_frames, axis=0), np.array([-R @ c for c in centres])


def _observe(project, n, X):
    """Every frame observes every point in its view: (obs_point, obs_image)."""
    op, oi = [], []
    for k in range(n):
        uv, z = project(k, X)
        v = np.nonzero((z > 0) & np.all((uv >= 0) & (uv < [W, H]), axis=1))[0]
        op.append(v)
        oi.append(np.full(len(v), k))
    return np.concatenate(op), np.concatenate(oi)


def test_phantom_behind_a_facade_is_unseen_by_the_frames_between():
    # Facade 6.5 m away (the view is 8.3 m wide); map frames 4 m apart; a texture repeating every 12 m
    # matches frames 0 and 3, whose only shared view lies >= 12 m / 1.28 = 9.4 m deep: the phantom is at 15 m.
    rng = np.random.default_rng(0)
    for R in (np.eye(3), Rotation.from_rotvec([0.3, 1.2, -0.4]).as_matrix()):
        Rs, ts = _street(R, 5, 4.0)
        project = _projector(Rs, ts)
        facade = 6.5 * R[2] + np.outer(rng.uniform(-4, 20, 2000), R[0]) + np.outer(rng.uniform(-3, 3, 2000), R[1])
        op, oi = _observe(project, 5, facade)
        phantom = 15.0 * R[2] + np.outer(rng.uniform(5.5, 6.5, 50), R[0]) + np.outer(rng.uniform(-2, 2, 50), R[1])
        for k in (0, 3):
            uv, z = project(k, phantom)
            assert np.all((z > 0) & np.all((uv >= 0) & (uv < [W, H]), axis=1))
        X = np.r_[facade, phantom]
        ph = len(facade) + np.arange(len(phantom))
        op = np.r_[op, ph, ph]
        oi = np.r_[oi, np.zeros(len(ph), int), np.full(len(ph), 3)]
        u = unseen_views(op, oi, X, project, 5, W, H, margin_px=10.0, **RULE)
        assert np.all(u[ph] == 2)                    # frames 1 and 2 have it in view
        assert np.all(u[: len(facade)] == 0)         # every facade point is seen by every frame in between
        n_obs = np.bincount(op, minlength=len(X))
        assert np.all(phantoms(u, n_obs)[ph]) and not phantoms(u, n_obs)[: len(facade)].any()


def test_missed_detection_border_margin_and_a_keypoint_like_the_point():
    # A forward camera: a point 20 m ahead seen by frames 0 and 2 but not 1 counts once; a point that
    # frame 1 sees within the margin of the border does not count; nor does a view with a keypoint
    # within the radius whose descriptor is close to the point's (the match failed, not the detection).
    Rs = np.repeat(np.eye(3)[None], 3, axis=0)
    ts = -np.array([[0, 0, 2.0 * k] for k in range(3)])
    project = _projector(Rs, ts)
    X = np.array([[1.0, 0.5, 20.0], [-316.0 / 500.0 * 24.0, 0.0, 26.0]])   # the second: 4 px from frame 1's border
    op, oi = np.array([0, 0, 1, 1]), np.array([0, 2, 0, 2])
    assert list(unseen_views(op, oi, X, project, 3, W, H, margin_px=10.0, **RULE)) == [1, 0]
    assert list(unseen_views(op, oi, X, project, 3, W, H, margin_px=0.0, **RULE)) == [1, 1]
    uv1 = project(1, X[:1])[0][0]
    rng = np.random.default_rng(3)
    d_point = rng.uniform(0, 1, 128)
    d_point /= np.linalg.norm(d_point)
    other = rng.uniform(0, 1, 128)
    for kp_xy, kp_desc, expected in [(uv1 + [2.0, 1.0], d_point * 200, 0),      # a keypoint like it: seen
                                     (uv1 + [9.0, 0.0], d_point * 200, 1),      # too far from the projection
                                     (uv1 + [1.0, 0.0], other * 200, 1)]:       # another descriptor
        kps = [(np.zeros((0, 2)), np.zeros((0, 128))), (kp_xy[None], kp_desc[None]), (np.zeros((0, 2)), np.zeros((0, 128)))]
        u = unseen_views(op, oi, X, project, 3, W, H, margin_px=10.0, keypoints=kps,
                         point_desc=np.array([d_point, d_point]), radius_px=4.0, max_desc_dist=0.5)
        assert u[0] == expected
    # The rule: a two-view point with one miss is a phantom; a four-view point with one is not.
    assert phantoms(np.array([1, 1, 2, 1, 0]), np.array([2, 4, 3, 3, 2])).tolist() == [True, False, True, False, False]


def test_without_points_renumbers_the_rest():
    tri = Triangulated(xyz=np.arange(12.0).reshape(4, 3), error_px=np.array([0.1, 0.2, 0.3, 0.4]),
                       obs_keep=np.array([True, True, False, True, True, True]),
                       obs_point=np.array([0, 1, -1, 2, 3, 1]), n_tracks_in=5)
    out = without_points(tri, np.array([False, True, False, False]))
    assert out.xyz.tolist() == [[0, 1, 2], [6, 7, 8], [9, 10, 11]]
    assert out.error_px.tolist() == [0.1, 0.3, 0.4]
    assert out.obs_point.tolist() == [0, -1, -1, 1, 2, -1]
    assert out.obs_keep.tolist() == [True, False, False, True, True, False]
    assert out.n_tracks_in == 5


def test_empty_maps_points_behind_and_beyond_the_last_observer():
    # No point, or no observation: nothing to count; a map whose every point is dropped keeps no observation.
    Rs = np.repeat(np.eye(3)[None], 3, axis=0)
    ts = -np.array([[0, 0, 2.0 * k] for k in range(3)])
    project = _projector(Rs, ts)
    assert len(unseen_views(np.zeros(0, int), np.zeros(0, int), np.zeros((0, 3)), project, 3, W, H, 0.0, **RULE)) == 0
    tri = Triangulated(np.zeros((0, 3)), np.zeros(0), np.zeros(4, bool), np.full(4, -1), 2)
    out = without_points(tri, np.zeros(0, bool))
    assert len(out.xyz) == 0 and not out.obs_keep.any() and (out.obs_point == -1).all()
    tri = Triangulated(np.ones((2, 3)), np.ones(2), np.ones(4, bool), np.array([0, 0, 1, 1]), 2)
    out = without_points(tri, np.ones(2, bool))
    assert len(out.xyz) == 0 and not out.obs_keep.any()
    # A point behind frame 1 (between its observers 0 and 2) is not missed there; frames after the last
    # observer never count.
    X = np.array([[0.0, 0.0, 1.5], [1.0, 0.5, 20.0]])
    op, oi = np.array([0, 0, 1, 1]), np.array([0, 2, 0, 1])
    assert list(unseen_views(op, oi, X, project, 3, W, H, 10.0, **RULE)) == [0, 0]

