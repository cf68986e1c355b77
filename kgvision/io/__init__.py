"""kgvision.io: the only code that opens lab media and manifests.

* ``read_manifest(lab) -> list[Run]`` and ``check_lab(lab) -> list[Problem]`` (runs.csv, checked
  against docs/lab_format.md; every problem is listed at once);
* ``iter_frames(path)``: frames streamed from a video, a frame folder or an image;
* ``sample_frames(path, n)``: a few frames spread over the media, for background models;
* ``media_info(path)``, ``read_image(path)``.
"""
from kgvision.io._manifest import MANIFEST, Run, check_lab, read_manifest
from kgvision.io._media import (MediaInfo, frame_files, iter_frames, media_info, natural_key,
                                probe_media, read_image, sample_frames)

__all__ = ["MANIFEST", "Run", "check_lab", "read_manifest", "MediaInfo", "frame_files",
           "iter_frames", "media_info", "natural_key", "probe_media", "read_image",
           "sample_frames"]
