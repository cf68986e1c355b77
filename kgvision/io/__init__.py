"""kgvision.io: the only code that opens lab media and manifests.

* ``read_manifest(lab) -> list[Run]`` and ``check_lab(lab) -> list[Problem]`` (runs.csv, checked
  against docs/lab_format.md; every problem is listed at once);
* ``iter_frames(path)``: frames streamed from a video, a frame folder or an image;
* ``sample_frames(path, n)``: a few frames spread over the media, for background models;
* ``media_info(path)``, ``read_image(path)``;
* ``iter_frames_native(path)``: the frames at their own depth (12-bit cine, 16-bit TIFF);
* ``write_cine(path, frames, fps)``, ``read_cine_header(path)``: Phantom ``.cine`` files;
* ``MediaError``: a truncated, corrupt or undecodable media file (a ``UserError``).
"""
from kgvision.io._manifest import MANIFEST, Run, check_lab, read_manifest
from kgvision.io._cine import MediaError, read_cine_header, write_cine
from kgvision.io._media import (MediaInfo, depth_from_max, frame_files, iter_frames,
                                iter_frames_native, media_info, natural_key, open_media,
                                probe_media, read_image, sample_frames, to_uint8)

__all__ = ["MANIFEST", "Run", "check_lab", "read_manifest", "MediaInfo", "frame_files",
           "iter_frames", "media_info", "natural_key", "probe_media", "read_image",
           "sample_frames", "MediaError", "read_cine_header", "write_cine", "depth_from_max",
           "iter_frames_native", "open_media", "to_uint8"]
