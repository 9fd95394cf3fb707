"""MediaPipe Holistic over a video: the peer of `monocap detect` in bench/real.py.

Run by the peer's own interpreter (``build/bench-mediapipe/bin/python``, with the
``mediapipe==0.10.14`` wheel and its OpenCV), never by monocap's: ``python
bench/peer_holistic.py VIDEO``. Reads every frame with OpenCV, converts it to RGB and runs
Holistic (model_complexity 1, tracking between frames, as its documentation shows), keeping
the landmarks in memory; prints the frame count and how many had a body.
"""

from __future__ import annotations

import sys


def main(path: str) -> int:
    import cv2
    import mediapipe as mp

    cap = cv2.VideoCapture(path)
    frames = bodies = 0
    kept = []
    with mp.solutions.holistic.Holistic(model_complexity=1) as holistic:
        while True:
            ok, image = cap.read()
            if not ok:
                break
            result = holistic.process(cv2.cvtColor(image, cv2.COLOR_BGR2RGB))
            frames += 1
            bodies += result.pose_landmarks is not None
            kept.append(
                (
                    result.pose_landmarks,
                    result.left_hand_landmarks,
                    result.right_hand_landmarks,
                    result.face_landmarks,
                )
            )
    cap.release()
    print(f"{frames} frames, {bodies} with a body")
    return 0 if frames else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
