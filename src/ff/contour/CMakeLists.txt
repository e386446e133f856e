# ff::contour: contours of bright / dark regions in IR images with sub-pixel scanline crossings
# and normals, contour-based stereo by dynamic programming per scanline and the post-processing
# along the contour (thesis 3.3-3.3.4).
ff_add_library(contour
  SOURCES contour.cc contour_stereo.cc postprocess.cc
  HEADERS contour.h contour_stereo.h postprocess.h
  DEPS ff::core
  PRIVATE_DEPS opencv_imgproc)

ff_add_test(contour_test
  SOURCES contour_test.cc contour_stereo_test.cc postprocess_test.cc
  DEPS ff::contour opencv_imgproc)
