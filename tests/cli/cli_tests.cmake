# CLI tests of `freeform info` and `freeform eval trajectory`: bad input (missing path, corrupt
# or truncated PNG, wrong image size, empty or malformed list, unknown scheme, nonsense option
# values) must give exit code 2, one line on stderr naming the file and the problem, and no
# partial output file; plus the done-when checks on the shared TUM data.
# Included from tests/CMakeLists.txt when the freeform target exists.

add_executable(ff_cli_fixtures ${CMAKE_CURRENT_LIST_DIR}/make_fixtures.cc)
target_link_libraries(ff_cli_fixtures PRIVATE ff::io)
ff_set_flags(ff_cli_fixtures)
set_target_properties(ff_cli_fixtures PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)

set(_ff_cli_scratch ${CMAKE_BINARY_DIR}/test_scratch/cli)
set(_ff_cli_data ${PROJECT_SOURCE_DIR}/../shared/data)
add_test(NAME cli_fixtures COMMAND ff_cli_fixtures ${_ff_cli_scratch})
set_tests_properties(cli_fixtures PROPERTIES FIXTURES_SETUP ff_cli_inputs LABELS cli)

# ff_cli_test(NAME ARGS a|b|c [RC 2] [STDERR re] [STDOUT re] [NO_FILE path] [JSON_BELOW k=v|...]
#             [REQUIRE path])
function(ff_cli_test name)
  cmake_parse_arguments(ARG "" "ARGS;RC;STDERR;STDOUT;NO_FILE;JSON_BELOW;REQUIRE" "" ${ARGN})
  if(NOT DEFINED ARG_RC)
    set(ARG_RC 2)
  endif()
  set(defs -DFF_EXE=$<TARGET_FILE:freeform> "-DFF_ARGS=${ARG_ARGS}" -DFF_EXPECT_RC=${ARG_RC})
  foreach(opt STDERR STDOUT NO_FILE JSON_BELOW REQUIRE)
    if(DEFINED ARG_${opt})
      set(var ${opt})
      if(opt STREQUAL "STDERR" OR opt STREQUAL "STDOUT")
        set(var ${opt}_REGEX)
      elseif(opt STREQUAL "REQUIRE")
        set(var REQUIRE_PATH)
      endif()
      list(APPEND defs "-DFF_${var}=${ARG_${opt}}")
    endif()
  endforeach()
  add_test(NAME cli_${name} COMMAND ${CMAKE_COMMAND} ${defs} -P ${CMAKE_CURRENT_FUNCTION_LIST_DIR}/check_cli.cmake)
  set_tests_properties(cli_${name} PROPERTIES FIXTURES_REQUIRED ff_cli_inputs LABELS cli TIMEOUT 120
                       SKIP_REGULAR_EXPRESSION "SKIP: shared data")
endfunction()

set(S ${_ff_cli_scratch})
set(E "^freeform: error: ")

# --- freeform info: bad input ---
ff_cli_test(info_missing_dir ARGS "info|tum:${S}/no_such_dir"
            STDERR "${E}.*no_such_dir: no such directory")
ff_cli_test(info_not_a_sequence ARGS "info|tum:${S}/traj"
            STDERR "${E}.*traj: not a TUM sequence folder \\(no depth.txt\\)")
ff_cli_test(info_truncated_png ARGS "info|tum:${S}/tum_truncated"
            STDERR "${E}.*tum_truncated/depth/11.000000.png: truncated or corrupt PNG data")
ff_cli_test(info_text_as_png ARGS "info|tum:${S}/tum_textpng"
            STDERR "${E}.*tum_textpng/depth/10.000000.png: not a PNG file")
ff_cli_test(info_wrong_size ARGS "info|tum:${S}/tum_wrongsize"
            STDERR "${E}.*tum_wrongsize/depth/10.000000.png: depth image is 320x240 but the calibration is 640x480")
ff_cli_test(info_empty_list ARGS "info|tum:${S}/tum_empty"
            STDERR "${E}.*tum_empty/depth.txt: empty list file")
ff_cli_test(info_malformed_list ARGS "info|tum:${S}/tum_malformed"
            STDERR "${E}.*tum_malformed/depth.txt:2: expected 'timestamp path'")
ff_cli_test(info_unknown_scheme ARGS "info|kinect9:${S}/tum_ok"
            STDERR "${E}.*unknown source scheme 'kinect9' \\(known schemes: .*tum")
ff_cli_test(info_no_scheme ARGS "info|${S}/tum_ok"
            STDERR "${E}.*not a source URI; write SCHEME:LOCATION, e.g. tum:${S}/tum_ok")
ff_cli_test(info_bad_query ARGS "info|tum:${S}/tum_ok?depth_factor=-1"
            STDERR "${E}.*depth_factor must be positive")
ff_cli_test(info_unknown_query_key ARGS "info|tum:${S}/tum_ok?depth_factr=1000"
            STDERR "${E}.*unknown key 'depth_factr'")
ff_cli_test(info_negative_max_frames ARGS "info|--max-frames|-3|tum:${S}/tum_ok"
            STDERR "${E}--max-frames must be >= 0")
ff_cli_test(info_7scenes_missing ARGS "info|7scenes:${S}/tum_ok"
            STDERR "${E}.*tum_ok: not a 7-Scenes sequence folder")

# --- freeform info: good input ---
ff_cli_test(info_tiny_ok ARGS "info|tum:${S}/tum_ok" RC 0
            STDOUT "\"depth_frames\": 3,.*\"duration_s\": 2\\.0")
ff_cli_test(info_tum_fr1_xyz ARGS "info|tum:${_ff_cli_data}/tum_fr1_xyz" RC 0
            REQUIRE ${_ff_cli_data}/tum_fr1_xyz
            STDOUT "\"depth_frames\": 798,.*\"duration_s\": 26\\.59")

# --- freeform eval trajectory: bad input, never a partial --out file ---
set(OUT ${S}/report.json)
ff_cli_test(eval_negative_max_diff
            ARGS "eval|trajectory|--gt|${S}/traj/gt.txt|--est|${S}/traj/gt.txt|--max-diff|-1|--out|${OUT}"
            STDERR "${E}--max-diff must be >= 0 seconds, got -1" NO_FILE ${OUT})
ff_cli_test(eval_zero_rpe_delta
            ARGS "eval|trajectory|--gt|${S}/traj/gt.txt|--est|${S}/traj/gt.txt|--rpe-delta|0|--out|${OUT}"
            STDERR "${E}--rpe-delta must be > 0 seconds" NO_FILE ${OUT})
ff_cli_test(eval_missing_gt
            ARGS "eval|trajectory|--gt|${S}/traj/nope.txt|--est|${S}/traj/gt.txt|--out|${OUT}"
            STDERR "${E}.*traj/nope.txt: no such file" NO_FILE ${OUT})
ff_cli_test(eval_malformed_gt
            ARGS "eval|trajectory|--gt|${S}/traj/gt_bad.txt|--est|${S}/traj/gt.txt|--out|${OUT}"
            STDERR "${E}.*traj/gt_bad.txt:3: expected 'timestamp tx ty tz qx qy qz qw'" NO_FILE ${OUT})
ff_cli_test(eval_empty_est
            ARGS "eval|trajectory|--gt|${S}/traj/gt.txt|--est|${S}/traj/empty.txt|--out|${OUT}"
            STDERR "${E}.*traj/empty.txt: no poses" NO_FILE ${OUT})
ff_cli_test(eval_no_matches
            ARGS "eval|trajectory|--gt|${S}/traj/gt.txt|--est|${S}/traj/est_other_clock.txt|--out|${OUT}"
            STDERR "${E}only 0 of 200 estimated poses have ground truth" NO_FILE ${OUT})
ff_cli_test(eval_out_dir_missing
            ARGS "eval|trajectory|--gt|${S}/traj/gt.txt|--est|${S}/traj/gt.txt|--out|${S}/no/dir/r.json"
            STDERR "${E}.*no/dir/r.json: cannot create file" NO_FILE ${S}/no/dir/r.json)

# --- freeform eval trajectory: good input ---
ff_cli_test(eval_self_is_zero ARGS "eval|trajectory|--gt|${S}/traj/gt.txt|--est|${S}/traj/gt.txt" RC 0
            STDOUT "\"poses_matched\": 200" JSON_BELOW "ate_m.rmse=1e-9|ate_m.max=1e-9|rpe.trans_rmse_mps=1e-9")
ff_cli_test(eval_tum_gt_self
            ARGS "eval|trajectory|--gt|${_ff_cli_data}/tum_fr1_xyz/groundtruth.txt|--est|${_ff_cli_data}/tum_fr1_xyz/groundtruth.txt"
            RC 0 REQUIRE ${_ff_cli_data}/tum_fr1_xyz
            STDOUT "\"poses_matched\": 3000" JSON_BELOW "ate_m.rmse=1e-9|rpe.trans_rmse_mps=1e-9")

# --- fuse: bad input fails with one line and writes no trajectory; a tiny run succeeds ---
ff_cli_test(fuse_missing_dir ARGS "fuse|--input|tum:${S}/no_such_dir|--out|${S}/fuse_missing"
            STDERR "${E}.*no_such_dir: no such directory" NO_FILE ${S}/fuse_missing)
ff_cli_test(fuse_bad_resolution ARGS "fuse|--input|sim:room?frames=2|--out|${S}/fuse_res|--resolution|100"
            STDERR "${E}volume: resolution must be a multiple of 8" NO_FILE ${S}/fuse_res)
ff_cli_test(fuse_unknown_scheme ARGS "fuse|--input|bogus:x|--out|${S}/fuse_scheme"
            STDERR "${E}.*unknown source scheme 'bogus'" NO_FILE ${S}/fuse_scheme)
ff_cli_test(fuse_truncated_png ARGS "fuse|--input|tum:${S}/tum_truncated|--out|${S}/fuse_trunc"
            STDERR "${E}.*" NO_FILE ${S}/fuse_trunc/trajectory.tum)
ff_cli_test(fuse_sim_small ARGS "fuse|--input|sim:room?frames=6|--out|${S}/fuse_ok|--quiet"
            RC 0 STDOUT "fuse: 6 frames \\(6 tracked, 0 lost\\)" REQUIRE ${S})

# digits: bad input fails with one line and writes nothing; a tiny built-in run succeeds
ff_cli_test(digits_eval_missing_poses ARGS "digits|eval|--poses|${S}/no_such_poses.json|--out|${S}/digits_missing"
            STDERR "${E}.*no_such_poses.json" NO_FILE ${S}/digits_missing)
ff_cli_test(digits_eval_corrupt_poses ARGS "digits|eval|--poses|${S}/traj/gt.txt|--out|${S}/digits_corrupt"
            STDERR "${E}.*gt.txt" NO_FILE ${S}/digits_corrupt)
ff_cli_test(digits_eval_bad_rate ARGS "digits|eval|--rate|0|--out|${S}/digits_rate"
            STDERR "${E}digits eval: rate must be in .* Hz, got 0" NO_FILE ${S}/digits_rate)
ff_cli_test(digits_run_bad_weights ARGS "digits|run|--input|builtin|--lambda-led|0|--lambda-las|0|--out|${S}/digits_w"
            STDERR "${E}ik: lambda_led and lambda_las" NO_FILE ${S}/digits_w)
ff_cli_test(digits_run_missing_input ARGS "digits|run|--input|${S}/nope.json|--out|${S}/digits_nope"
            STDERR "${E}.*nope.json" NO_FILE ${S}/digits_nope)
ff_cli_test(digits_eval_repeated_seed ARGS "digits|eval|--seeds|3,3|--no-limits|--out|${S}/digits_seeds_rep"
            STDERR "${E}digits eval: seed 3 is listed twice in --seeds" NO_FILE ${S}/digits_seeds_rep)
ff_cli_test(digits_eval_negative_seeds ARGS "digits|eval|--seeds|1,-2|--no-limits|--out|${S}/digits_seeds_neg"
            STDERR "${E}--seeds must be >= 0, got -2" NO_FILE ${S}/digits_seeds_neg)
ff_cli_test(digits_eval_two_seeds ARGS "digits|eval|--seeds|1,2|--duration|0.05|--no-limits|--calibration-views|6|--out|${S}/digits_seeds"
            RC 0 STDOUT "\"per_seed\".*\"seed\": 1,.*\"seed\": 2,.*\"seeds\"" REQUIRE ${S})
ff_cli_test(digits_run_small ARGS "digits|run|--input|builtin|--duration|0.2|--calibration-views|6|--out|${S}/digits_ok"
            RC 0 STDOUT "\"overlays\": 2" REQUIRE ${S})

# retrodepth: nonsense options and an unusable output folder fail with one line, before any
# rendering, and write nothing
ff_cli_test(retrodepth_eval_bad_trials ARGS "retrodepth|eval|--trials|0|--out|${S}/rd_trials"
            STDERR "${E}--trials must be >= 1, got 0" NO_FILE ${S}/rd_trials)
ff_cli_test(retrodepth_eval_bad_distance ARGS "retrodepth|eval|--hand-distance|5|--out|${S}/rd_dist"
            STDERR "${E}DepthEvalOptions: hand_distance_m must be in" NO_FILE ${S}/rd_dist)
ff_cli_test(retrodepth_eval_nan_distance ARGS "retrodepth|eval|--hand-distance|nan|--out|${S}/rd_nan"
            STDERR "${E}DepthEvalOptions: hand_distance_m must be in" NO_FILE ${S}/rd_nan)
ff_cli_test(retrodepth_eval_bad_repeats ARGS "retrodepth|eval|--speed-repeats|0|--out|${S}/rd_rep"
            STDERR "${E}--speed-repeats must be >= 1, got 0" NO_FILE ${S}/rd_rep)
ff_cli_test(retrodepth_eval_out_is_file ARGS "retrodepth|eval|--trials|1|--out|${S}/traj/gt.txt"
            STDERR "${E}.*traj/gt.txt: exists and is not a directory" NO_FILE ${S}/traj/gt.txt/summary.json)
ff_cli_test(retrodepth_eval_missing_poses ARGS "retrodepth|eval|--poses|${S}/no_poses.json|--out|${S}/rd_poses"
            STDERR "${E}.*no_poses.json" NO_FILE ${S}/rd_poses)
ff_cli_test(retrodepth_eval_bad_poses ARGS "retrodepth|eval|--poses|${S}/traj/gt.txt|--out|${S}/rd_bad_poses"
            STDERR "${E}.*traj/gt.txt" NO_FILE ${S}/rd_bad_poses)
ff_cli_test(retrodepth_eval_missing_forest ARGS "retrodepth|eval|--forest|${S}/no_forest.json|--out|${S}/rd_forest_eval"
            STDERR "${E}.*no_forest.json" NO_FILE ${S}/rd_forest_eval)
ff_cli_test(retrodepth_train_bad_poses_per_state ARGS "retrodepth|train|--poses-per-state|0|--out|${S}/rd_forest0.json"
            STDERR "${E}--poses-per-state must be >= 1, got 0" NO_FILE ${S}/rd_forest0.json)
ff_cli_test(retrodepth_train_no_folder ARGS "retrodepth|train|--out|${S}/no_dir/forest.json"
            STDERR "${E}.*no_dir/forest.json: folder .* does not exist" NO_FILE ${S}/no_dir/forest.json)
ff_cli_test(retrodepth_train_small ARGS "retrodepth|train|--poses-per-state|2|--seed|5|--out|${S}/rd_forest.json"
            RC 0 STDOUT "\"training_contours\": 16")
ff_cli_test(retrodepth_run_missing_input ARGS "retrodepth|run|--input|${S}/no_pairs|--out|${S}/rd_run_nope"
            STDERR "${E}.*no_pairs: not a folder of stereo pairs" NO_FILE ${S}/rd_run_nope)
ff_cli_test(retrodepth_run_no_calibration ARGS "retrodepth|run|--input|${S}/traj|--out|${S}/rd_run_nocal"
            STDERR "${E}.*traj/calibration.json: missing" NO_FILE ${S}/rd_run_nocal)
ff_cli_test(retrodepth_run_bad_key ARGS "retrodepth|run|--input|sim:retrodepth?colour=1|--out|${S}/rd_run_key"
            STDERR "${E}.*unknown key 'colour'" NO_FILE ${S}/rd_run_key)
ff_cli_test(retrodepth_run_bad_overlay ARGS "retrodepth|run|--input|sim:retrodepth|--overlay-every|-1|--out|${S}/rd_run_ov"
            STDERR "${E}--overlay-every must be >= 0, got -1" NO_FILE ${S}/rd_run_ov)
ff_cli_test(retrodepth_run_small ARGS "retrodepth|run|--input|sim:retrodepth?frames=2&views=10|--overlay-every|1|--out|${S}/rd_run_ok"
            RC 0 STDOUT "\"overlays\": 2")

# interaction layer (fuse --interact, eval touch): bad input fails with one line and writes
# nothing; a short interactive run on the simulator succeeds
ff_cli_test(fuse_interact_bad_ar ARGS "fuse|--input|sim:desk?frames=2|--out|${S}/fi_ar|--interact|--ar|cone:1@0,0,1"
            STDERR "${E}--ar 'cone:1@0,0,1': unknown kind 'cone'" NO_FILE ${S}/fi_ar)
ff_cli_test(fuse_interact_bad_ar_position ARGS "fuse|--input|sim:desk?frames=2|--out|${S}/fi_arp|--interact|--ar|sphere:0.1@0,x,1"
            STDERR "${E}--ar 'sphere:0.1@0,x,1': 'x' is not a number" NO_FILE ${S}/fi_arp)
ff_cli_test(fuse_overlay_needs_interact ARGS "fuse|--input|sim:desk?frames=2|--out|${S}/fi_ov|--overlay-every|5"
            STDERR "freeform: error: .*--overlay-every.*requires.*--interact" NO_FILE ${S}/fi_ov)
ff_cli_test(fuse_interact_missing_input ARGS "fuse|--input|tum:${S}/no_such_dir|--out|${S}/fi_missing|--interact"
            STDERR "${E}.*no_such_dir: no such directory" NO_FILE ${S}/fi_missing)
ff_cli_test(fuse_interact_small ARGS "fuse|--input|sim:desk?frames=20&path=static|--out|${S}/fi_ok|--interact|--overlay-every|10|--ar|sphere:0.05@0,0,1|--no-mesh|--quiet"
            RC 0 STDOUT "fuse --interact: 20 frames \\(20 tracked\\)" REQUIRE ${S})
ff_cli_test(eval_touch_not_sim ARGS "eval|touch|--input|tum:${S}/no_such_dir|--out|${S}/et_tum"
            STDERR "${E}eval touch: --input must be a sim: source" NO_FILE ${S}/et_tum)
ff_cli_test(eval_touch_no_hand ARGS "eval|touch|--input|sim:desk?frames=2|--out|${S}/et_nohand"
            STDERR "${E}eval touch: sim:desk\\?frames=2 has no hand" NO_FILE ${S}/et_nohand)
