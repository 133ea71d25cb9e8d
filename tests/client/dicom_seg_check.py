#!/usr/bin/python3
"""Reads a DICOM SEG with pydicom (Debian's python3-pydicom), an implementation independent of
the DCMTK that wrote it, and prints what the tests compare, one fact per line ("key values...",
tests/client/dicom_seg_check.h parses them): the segments, and per frame its segment, number of
set pixels, position, source image and pixels; with a series directory, also whether every referenced
image is one of its files (and of its study and frame of reference).

usage: dicom_seg_check.py SEG.dcm [SERIES_DIR]
"""
import os
import sys

import numpy
import pydicom
import pydicom.errors


def main():
    seg = pydicom.dcmread(sys.argv[1])
    pixels = seg.pixel_array  # Binary frames unpacked: (frames, rows, columns) of 0/1.
    if pixels.ndim == 2:
        pixels = pixels[None, ...]
    out = {
        "sop_class": str(seg.SOPClassUID),
        "modality": seg.Modality,
        "segmentation_type": seg.SegmentationType,
        "rows": int(seg.Rows),
        "columns": int(seg.Columns),
        "number_of_frames": int(seg.NumberOfFrames),
        "study": str(seg.StudyInstanceUID),
        "frame_of_reference": str(seg.FrameOfReferenceUID),
        "patient_id": str(seg.PatientID),
        "segments": [],
        "frames": [],
        "referenced_series": [],
        "referenced_instances": 0,
    }
    for s in seg.SegmentSequence:
        out["segments"].append({
            "number": int(s.SegmentNumber),
            "label": str(s.SegmentLabel),
            "algorithm_type": str(s.SegmentAlgorithmType),
            "lab": [int(v) for v in s.RecommendedDisplayCIELabValue],
        })
    for item in seg.ReferencedSeriesSequence:
        out["referenced_series"].append(str(item.SeriesInstanceUID))
        out["referenced_instances"] += len(item.ReferencedInstanceSequence)
    shared = seg.SharedFunctionalGroupsSequence[0]
    out["pixel_spacing"] = [float(v) for v in shared.PixelMeasuresSequence[0].PixelSpacing]
    out["orientation"] = [
        float(v) for v in shared.PlaneOrientationSequence[0].ImageOrientationPatient]
    for n, frame in enumerate(seg.PerFrameFunctionalGroupsSequence):
        source = frame.DerivationImageSequence[0].SourceImageSequence[0]
        out["frames"].append({
            "segment": int(frame.SegmentIdentificationSequence[0].ReferencedSegmentNumber),
            "position": [float(v) for v in frame.PlanePositionSequence[0].ImagePositionPatient],
            "source": str(source.ReferencedSOPInstanceUID),
            "count": int(pixels[n].sum()),
            # Every pixel: the frame (rows of columns) packed little-endian, in hex.
            "bits": numpy.packbits(pixels[n].astype(numpy.uint8).ravel(),
                                   bitorder="little").tobytes().hex(),
            "index": [int(v) for v in frame.FrameContentSequence[0].DimensionIndexValues],
        })
    if len(sys.argv) > 2:
        by_uid = {}
        for name in sorted(os.listdir(sys.argv[2])):
            try:
                ds = pydicom.dcmread(os.path.join(sys.argv[2], name), stop_before_pixels=True)
            except (pydicom.errors.InvalidDicomError, OSError):
                continue  # Not DICOM (a note, a dangling link).
            by_uid[str(ds.SOPInstanceUID)] = ds
        sources = [by_uid.get(f["source"]) for f in out["frames"]]
        out["sources_in_series"] = all(s is not None for s in sources)
        out["sources_share_study_and_frame"] = all(
            s is not None and str(s.StudyInstanceUID) == out["study"]
            and str(s.FrameOfReferenceUID) == out["frame_of_reference"] for s in sources)
        # Each frame's position is its source image's position.
        out["positions_match_sources"] = all(
            s is not None and max(abs(float(a) - b) for a, b in zip(
                s.ImagePositionPatient, f["position"])) < 1e-3
            for s, f in zip(sources, out["frames"]))
        out["series_images"] = len(by_uid)
    for key in ("sop_class", "modality", "segmentation_type", "rows", "columns",
                "number_of_frames", "study", "frame_of_reference", "patient_id",
                "referenced_instances", "sources_in_series", "sources_share_study_and_frame",
                "positions_match_sources", "series_images"):
        if key in out:
            value = out[key]
            print(key, int(value) if isinstance(value, bool) else value)
    for uid in out["referenced_series"]:
        print("referenced_series", uid)
    print("pixel_spacing", *out["pixel_spacing"])
    print("orientation", *out["orientation"])
    for s in out["segments"]:  # The name last: it may hold spaces.
        print("segment", s["number"], *s["lab"], s["algorithm_type"], s["label"])
    for f in out["frames"]:
        print("frame", f["segment"], f["count"], *f["position"], f["source"], f["bits"])


if __name__ == "__main__":
    main()
