"""Tracker `kalman-blob` on synthetic video: accuracy, occlusion flags, re-acquisition."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from filterpy.kalman import KalmanFilter

from workbench.scene import MarkerSpec
from workbench.vision.blobs import Blob, ColourMatch, WindowSearch, find_blobs, hsv_from_rgb
from workbench.vision.video import VideoFile, decoder_threads, prefetched
from workbench_plugins.kalman_blob import (
    CameraFilters,
    FrameSearch,
    KalmanBlobTracker,
    MarkerTrack,
    Prediction,
    TrackerSettings,
    TrackingError,
    assigned,
)

SIZE_PX = (320, 240)
MARKERS = [
    MarkerSpec("red", (230, 40, 40)),
    MarkerSpec("green", (40, 200, 60)),
    MarkerSpec("blue", (40, 80, 230)),
]
FRAMES = 60
OCCLUDED = range(20, 26)  # frames in which the occluder covers the green marker
RADIUS_PX = 4.0


def marker_paths() -> np.ndarray:
    """True centres [marker, frame, (u, v)]: smooth curves crossing the image."""
    t = np.linspace(0.0, 1.0, FRAMES)
    base = np.stack([60 + 200 * t**2 * (3 - 2 * t), 120 + 50 * np.sin(3 * t)], axis=-1)
    return np.stack([base + offset for offset in ([0, 0], [25, 12], [-15, 30])])


def render(
    paths: np.ndarray,
    seed: int = 0,
    markers: list[MarkerSpec] = MARKERS,
    occluded: tuple[int, range] = (1, OCCLUDED),
) -> list[np.ndarray]:
    """Frames: a wood-like background, shaded marker discs, an occluder over one marker in
    some frames (`occluded`: marker index, frames), pixel noise."""
    generator = np.random.default_rng(seed)
    width, height = SIZE_PX
    background = np.zeros((height, width, 3), np.uint8)
    background[:] = (200, 170, 130)
    background = cv2.GaussianBlur(
        np.clip(background + generator.normal(0, 8, background.shape), 0, 255).astype(np.uint8),
        (7, 7),
        0,
    )
    frames = []
    for index in range(FRAMES):
        image = background.copy()
        for marker, path in zip(markers, paths, strict=True):
            centre = tuple(round(c * 16) for c in path[index])
            cv2.circle(image, centre, int(RADIUS_PX * 16), marker.color_rgb, -1, cv2.LINE_AA, 4)
        if index in occluded[1]:
            u, v = paths[occluded[0], index]
            cv2.rectangle(
                image, (int(u) - 12, int(v) - 12), (int(u) + 12, int(v) + 12), (225, 180, 160), -1
            )
        noisy = image + generator.normal(0, 2.0, image.shape)
        frames.append(np.clip(noisy, 0, 255).astype(np.uint8))
    return frames


@pytest.fixture(scope="module")
def tracked():
    paths = marker_paths()
    tracker = KalmanBlobTracker()
    return paths, tracker.track_video(render(paths), MARKERS, FRAMES)


def test_visible_markers_are_found_within_a_fraction_of_a_pixel(tracked) -> None:
    paths, (pixels, visible, _) = tracked
    errors = np.linalg.norm(pixels - paths, axis=-1)[visible]
    assert visible[[0, 2]].all()
    assert np.median(errors) < 0.25
    assert np.percentile(errors, 95) < 0.6


def test_occlusion_is_flagged_and_predicted(tracked) -> None:
    paths, (pixels, visible, predicted) = tracked
    assert not visible[1, list(OCCLUDED)].any()
    assert predicted[1, list(OCCLUDED)].all()
    prediction_error = np.linalg.norm(pixels[1, list(OCCLUDED)] - paths[1, list(OCCLUDED)], axis=-1)
    assert prediction_error.max() < 6.0
    assert not predicted[[0, 2]].any()


def test_marker_is_reacquired_within_two_frames(tracked) -> None:
    paths, (pixels, visible, _) = tracked
    back = OCCLUDED.stop
    assert visible[1, back : back + 2].any()
    assert visible[1, back + 2 :].all()
    assert np.linalg.norm(pixels[1, back + 2] - paths[1, back + 2]) < 0.5


def test_the_search_is_gated_to_the_prediction() -> None:
    """A second blob of the same colour far from the marker never takes its place."""
    paths = marker_paths()
    frames = render(paths)
    for image in frames[10:]:
        cv2.circle(image, (300, 20), 5, MARKERS[0].color_rgb, -1, cv2.LINE_AA)
    pixels, visible, _ = KalmanBlobTracker().track_video(frames, MARKERS, FRAMES)
    errors = np.linalg.norm(pixels[0] - paths[0], axis=-1)
    assert visible[0].all() and errors.max() < 1.0


def test_markers_of_close_colours_keep_their_identities() -> None:
    """Thumb and index 10 degrees of hue apart (each colour's match takes the other's pixels)
    pass 18 px from each other, and the index is hidden meanwhile: neither takes the other's
    blob, and the index is found again when it comes back."""
    hand = [MarkerSpec("thumb", (20, 220, 220)), MarkerSpec("index", (20, 200, 235))]
    thumb = ColourMatch.from_rgb(hand[0].color_rgb)
    assert thumb.mask(hsv_from_rgb(np.array([[hand[1].color_rgb]], np.uint8)))[0, 0]
    t = np.linspace(0.0, 1.0, FRAMES)
    paths = np.stack(
        [
            np.stack([60 + 200 * t, 100 + 0 * t], axis=-1),
            np.stack([260 - 200 * t, 118 + 0 * t], axis=-1),
        ]
    )
    hidden = range(24, 34)  # the index, while the two pass each other at frame 30
    pixels, visible, _ = KalmanBlobTracker().track_video(
        render(paths, markers=hand, occluded=(1, hidden)), hand, FRAMES
    )
    errors = np.linalg.norm(pixels - paths, axis=-1)
    assert visible[0].all() and errors[0].max() < 1.0
    assert not visible[1, list(hidden)].any()
    assert visible[1, hidden.stop + 2 :].all() and errors[1][visible[1]].max() < 1.0


def test_a_marker_never_seen_is_an_error(tmp_path) -> None:
    frames = render(marker_paths())
    folder = tmp_path / "cam0"
    folder.mkdir()
    for index, image in enumerate(frames[:5]):
        cv2.imwrite(str(folder / f"{index}.png"), cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    from workbench.vision.video import PngFolder

    video = PngFolder.open(folder)
    absent = [*MARKERS, MarkerSpec("purple", (150, 60, 220))]
    with pytest.raises(
        TrackingError, match=r"marker 'purple' \(RGB \[150, 60, 220\]\) never found"
    ):
        KalmanBlobTracker().track({"cam0": video}, absent, 15.0, lambda *args: None)


def test_colour_match_separates_the_sample_colours() -> None:
    colours = [
        (230, 40, 40),
        (40, 200, 60),
        (40, 80, 230),
        (240, 220, 40),
        (255, 0, 255),
        (250, 140, 30),
        (40, 220, 220),
        (150, 60, 220),
    ]
    image = np.array([colours], dtype=np.uint8)
    hsv = hsv_from_rgb(image)
    for index, colour in enumerate(colours):
        matched = ColourMatch.from_rgb(colour).mask(hsv)[0] > 0
        assert matched[index] and matched.sum() == 1, colour
    assert find_blobs(hsv, ColourMatch.from_rgb(colours[0]), min_area_px=1)[0].u == 0.0


def test_prefetched_frames_keep_their_order_and_raise_where_reading_fails() -> None:
    def frames():
        yield from (np.full((2, 2, 3), index, np.uint8) for index in range(20))
        raise ValueError("frame 20 cannot be read")

    seen = []
    with pytest.raises(ValueError, match="frame 20"):
        for frame in prefetched(frames(), depth=3):
            seen.append(int(frame[0, 0, 0]))
    assert seen == list(range(20))
    assert [int(f[0, 0, 0]) for f in prefetched(iter([np.zeros((1, 1, 3), np.uint8)]))] == [0]


def test_windows_searched_together_find_what_each_window_finds_alone() -> None:
    """The batched search is `find_blobs` on each window: blobs cut by a window's edge, blobs
    with holes (thin and thick), specks, several blobs per window, hues that wrap around."""
    image = render(marker_paths())[30]
    cv2.circle(image, (150, 60), 9, MARKERS[0].color_rgb, -1)
    cv2.circle(image, (150, 60), 4, (200, 170, 130), -1)  # a thick hole
    cv2.circle(image, (200, 60), 6, MARKERS[2].color_rgb, -1)
    image[60, 200] = (200, 170, 130)  # a thin hole
    image[40:42, 185] = MARKERS[2].color_rgb  # a speck
    cv2.circle(image, (220, 65), 3, MARKERS[2].color_rgb, -1)
    colours = [ColourMatch.from_rgb(marker.color_rgb) for marker in MARKERS]
    windows = [
        ((130, 40, 171, 81), colours[0]),
        ((140, 50, 160, 70), colours[0]),
        ((180, 35, 240, 90), colours[2]),
        ((0, 0, 320, 240), colours[1]),
        ((203, 50, 230, 75), colours[2]),
        ((10, 10, 10, 30), colours[1]),
    ]
    together = WindowSearch()(image, windows, 4)
    for ((left, top, right, bottom), colour), blobs in zip(windows, together, strict=True):
        window = np.ascontiguousarray(image[top:bottom, left:right])
        alone = find_blobs(hsv_from_rgb(window), colour, 4, (left, top)) if right > left else []
        assert blobs == alone


def test_marker_filter_predicts_constant_velocity_and_converges() -> None:
    filters = CameraFilters(TrackerSettings(), 2)
    filters.start(0, (10.0, 20.0))
    filters.start(1, (5.0, 5.0))
    for frame in range(1, 30):
        prediction, still = filters.predict()
        filters.update({0: (10.0 + 2.0 * frame, 20.0 - frame), 1: (5.0, 5.0)})
    assert prediction.u == pytest.approx(68.0, abs=0.05)
    assert prediction.v == pytest.approx(-9.0, abs=0.05)
    assert filters.rate(0) == pytest.approx((2.0, -1.0), abs=0.01)
    assert prediction.variance_px2 > 0.25
    assert (still.u, still.v) == pytest.approx((5.0, 5.0), abs=1e-6)  # blocks never couple


def test_camera_filters_are_each_markers_own_kalman_filter() -> None:
    """A camera's markers share one filter (two state columns, u and v): each marker's
    predictions match a filterpy filter of its own, state (u, v, du, dv), through occlusions
    and a late start."""
    settings = TrackerSettings()
    generator = np.random.default_rng(3)
    filters = CameraFilters(settings, 3)
    own = {}
    for frame in range(40):
        if frame == 0:
            for marker in (0, 1):
                filters.start(marker, (100.0 * marker, 50.0))
                own[marker] = single_marker_filter(settings, (100.0 * marker, 50.0))
        if frame == 12:
            filters.start(2, (30.0, 40.0))
            own[2] = single_marker_filter(settings, (30.0, 40.0))
        predictions = filters.predict()
        measured = {}
        for marker, kalman in own.items():
            kalman.predict()
            variance = kalman.P[0, 0] + settings.measurement_sigma_px**2
            assert (predictions[marker].u, predictions[marker].v) == pytest.approx(kalman.x[:2])
            assert predictions[marker].variance_px2 == pytest.approx(variance)
            if not (marker == 1 and 20 <= frame < 26):  # marker 1 hidden
                pixel = kalman.x[:2] + generator.normal(0.0, 2.0, 2)
                measured[marker] = tuple(pixel)
                kalman.update(pixel)
        filters.update(measured)


def single_marker_filter(settings: TrackerSettings, pixel: tuple[float, float]) -> KalmanFilter:
    """The textbook constant-velocity filter of one marker, at rest at `pixel`."""
    kalman = KalmanFilter(dim_x=4, dim_z=2)
    kalman.F = np.array([[1, 0, 1, 0], [0, 1, 0, 1], [0, 0, 1, 0], [0, 0, 0, 1]], dtype=float)
    kalman.H = np.eye(2, 4)
    kalman.R = np.eye(2) * settings.measurement_sigma_px**2
    acceleration = np.array([[0.25, 0.5], [0.5, 1.0]]) * settings.acceleration_sigma_px**2
    kalman.Q = np.kron(acceleration, np.eye(2))
    kalman.x = np.array([pixel[0], pixel[1], 0.0, 0.0])
    kalman.P = np.diag([settings.measurement_sigma_px**2] * 2 + [100.0, 100.0])
    return kalman


def test_video_decodes_the_same_frames_on_any_number_of_threads(tmp_path) -> None:
    path = tmp_path / "clip.mp4"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 30.0, SIZE_PX)
    for frame in render(marker_paths())[:12]:
        writer.write(cv2.cvtColor(frame, cv2.COLOR_RGB2BGR))
    writer.release()
    video = VideoFile.open(path)
    assert video.threads == decoder_threads() >= 1
    by_threads = [list(VideoFile(path, 12, SIZE_PX, threads).frames()) for threads in (0, 1, 2)]
    assert len(by_threads[0]) == 12
    for frames in by_threads[1:]:
        assert all(np.array_equal(a, b) for a, b in zip(by_threads[0], frames, strict=True))


def test_decoding_leaves_a_core_to_the_tracker(monkeypatch) -> None:
    monkeypatch.setattr("os.sched_getaffinity", lambda pid: {0, 1, 2, 3}, raising=False)
    assert decoder_threads() == 3
    monkeypatch.setattr("os.sched_getaffinity", lambda pid: {0}, raising=False)
    assert decoder_threads() == 1


@pytest.mark.parametrize("usual_px", [0.0, 50.0])
@pytest.mark.parametrize("offset", [(du, dv) for du in range(4) for dv in range(4)])
def test_a_frame_wide_search_finds_the_smallest_blob_it_would_take(offset, usual_px) -> None:
    """A lost marker's blob as small as it would take whole (`smallest_taken_px`: 4 px, 2 x 2,
    before any marker is seen; 15 px, a 4 x 4 square, among markers of 50 px) is a candidate
    wherever it lies: the frame is sampled at that blob's side, not coarser."""
    settings = TrackerSettings()
    filters = CameraFilters(settings, 1)
    track = MarkerTrack(settings.colour_match(MARKERS[1].color_rgb), settings, filters, 0)
    if usual_px:
        track.settle(Blob(20.0, 20.0, int(usual_px)), 0.0, Prediction(20.0, 20.0, 1.0))
    smallest = settings.smallest_taken_px([track])
    side = math.ceil(math.sqrt(smallest))
    assert side == (2 if not usual_px else 4)
    image = np.zeros((SIZE_PX[1], SIZE_PX[0], 3), np.uint8)
    image[:] = (200, 170, 130)
    u, v = 101 + offset[0], 77 + offset[1]
    image[v : v + side, u : u + side] = MARKERS[0].color_rgb
    search = FrameSearch(image, 0, settings.min_area_px, WindowSearch(), smallest)
    windows = search.candidates(settings.colour_match(MARKERS[0].color_rgb))
    assert any(
        left <= u and u + side <= right and top <= v and v + side <= bottom
        for left, top, right, bottom in windows
    ), windows


def test_a_lost_marker_does_not_take_the_rim_of_another() -> None:
    """Where a green marker's colour blends with the carton's, its rim shows a lime hue: a
    lost lime marker takes its own blob farther off in hue, not that rim beside the green."""
    settings = TrackerSettings()
    filters = CameraFilters(settings, 2)
    colours = [settings.colour_match(rgb) for rgb in ((30, 200, 50), (140, 230, 30))]
    green, lime = (MarkerTrack(colour, settings, filters, i) for i, colour in enumerate(colours))
    green.settle(Blob(100.0, 80.0, 12), 0.0, Prediction(100.0, 80.0, 1.0))  # tracked
    predictions = filters.predict()
    rim = Blob(102.2, 80.6, 5, hue_offset_deg=2.0)
    own = Blob(60.0, 90.0, 12, hue_offset_deg=6.0)
    chosen = assigned([green, lime], [[Blob(100.0, 80.0, 12)], [rim, own]], predictions)
    assert chosen == [Blob(100.0, 80.0, 12), own]
