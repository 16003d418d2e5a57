// Target: the NIfTI, MetaImage and TIFF readers. The first input byte picks the file name
// (its low two bits: 0 .nii, 1 .mha, 2 .nii.gz, read through zlib's gzip reader, 3 .tif),
// the rest is the file. A .hdr pair and a .mhd data file are not exercised here (the readers open
// them with the same code as their single-file forms).
#include "fuzz_common.hpp"
extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  static const std::string paths[] = {mdt_fuzz::scratch_file("volfmt", ".nii"), mdt_fuzz::scratch_file("volfmt", ".mha"),
                                      mdt_fuzz::scratch_file("volfmt", ".nii.gz"), mdt_fuzz::scratch_file("volfmt", ".tif")};
  const std::string& path = paths[data[0] & 3];
  mdt_fuzz::write_scratch(path, data + 1, size - 1);
  (void)mdt::read_volume(path, mdt_fuzz::volume_limits());
  return 0;
}
