# Verilator testbenches of hw/rtl against the C++ golden model (ravven_tag_core of this checkout,
# built with CMake, -DRAVVEN_CORE_ONLY=ON).
#   make -C hw/sim            build and run the CI slice
#   make -C hw/sim FULL=1     the full frame set (the largest sizes too)
# BUILD: where objects go (default .ws/rtl of the checkout); JUNIT: a JUnit XML to write.
ROOT   := $(abspath $(dir $(lastword $(MAKEFILE_LIST)))/../..)
BUILD  ?= $(ROOT)/.ws/rtl
RTL    := $(wildcard $(ROOT)/hw/rtl/*.v)
JOBS   ?= 2
JUNIT  ?=
# CORE_LIB: the golden model; default the CMake build below, or a built one (`make rtl-test` passes
# the catkin workspace's libravven_tag_core.so).
comma := ,
CORE_LIB ?= $(BUILD)/core/libravven_tag_core.a
CORE_LINK := $(CORE_LIB) $(if $(filter %.so,$(CORE_LIB)),-Wl$(comma)-rpath$(comma)$(dir $(CORE_LIB))) -lhwy
OPENCV_CFLAGS := $(shell pkg-config --cflags opencv4 2>/dev/null)
OPENCV_LIBS   := $(if $(OPENCV_CFLAGS),$(shell pkg-config --libs-only-L opencv4) -lopencv_imgcodecs -lopencv_imgproc -lopencv_core)
OPENCV_DEF    := $(if $(OPENCV_CFLAGS),-DRVT_WITH_OPENCV)
# The AprilTag photos from the repository's test/data; the ViSP photo (GPL-2, kept out of the
# repository) when the peer data lies beside the checkout.
PEER   ?= $(ROOT)/../shared/peer-data
IMAGES ?= $(wildcard $(ROOT)/test/data/apriltag-test/*.jpg $(PEER)/visp-apriltag/*.png)
# Frames rendered by dump_frames: a slice of the flight bag around its busiest frame, and frames of
# the synthetic set. FRAMES=0 skips them.
FLIGHT_FRAMES ?= $(if $(FULL),120,44)
SYNTH_FRAMES ?= $(if $(FULL),24,6)
FRAMES ?= 1
FRAME_DIR := $(BUILD)/frames-$(FLIGHT_FRAMES)-$(SYNTH_FRAMES)
TB_ARGS ?= $(if $(FULL),--full) $(if $(JUNIT),--junit $(JUNIT)) \
  $(if $(filter 1,$(FRAMES)),--sequence $(FRAME_DIR)/flight $(if $(FULL),--sequence-sets 0$(comma)1$(comma)7)) \
  --images $(IMAGES) $(if $(filter 1,$(FRAMES)),$(wildcard $(FRAME_DIR)/synth_*.pgm))
VFLAGS := --cc --exe --build -j $(JOBS) -O3 --x-assign fast --x-initial fast \
  -Wno-WIDTH -Wno-UNUSED -Wno-DECLFILENAME

.PHONY: all run clean FORCE
all: run

# The golden model: the core library as the package builds it (Highway kernels included); cmake
# rebuilds only what changed, and the testbenches relink only when the library did.
$(BUILD)/core/libravven_tag_core.a: FORCE
	@mkdir -p $(BUILD)
	@cmake -S $(ROOT) -B $(BUILD)/core -DRAVVEN_CORE_ONLY=ON -DCMAKE_BUILD_TYPE=Release > $(BUILD)/core.configure.log 2>&1 \
	  || { cat $(BUILD)/core.configure.log; exit 1; }
	@cmake --build $(BUILD)/core -j$(JOBS) --target ravven_tag_core > $(BUILD)/core.build.log 2>&1 \
	  || { tail -40 $(BUILD)/core.build.log; exit 1; }

$(BUILD)/tb_frontend_pixels/Vfrontend_pixels: $(RTL) tb_frontend_pixels.cpp $(CORE_LIB)
	@mkdir -p $(BUILD)
	@verilator $(VFLAGS) --top-module frontend_pixels -Mdir $(BUILD)/tb_frontend_pixels \
	  -CFLAGS "-std=c++17 -O2 -I$(ROOT)/include $(OPENCV_CFLAGS) $(OPENCV_DEF)" \
	  -LDFLAGS "$(CORE_LINK) $(OPENCV_LIBS) -lpthread" \
	  $(RTL) $(abspath tb_frontend_pixels.cpp) -o Vfrontend_pixels > $(BUILD)/tb_frontend_pixels.build.log 2>&1 \
	  || { tail -40 $(BUILD)/tb_frontend_pixels.build.log; exit 1; }

# SEGMENT_CAPACITY of the tops (the C++ default, kDefaultSegmentCapacity) and a list region's bytes
CAP    ?= 4096
REGION := $$(( (2 * (23 * $(CAP) + 27) + 7) / 8 * 8 ))
# The top at one layout (64 x 48, 3 buffers): the register page and the words.
TOP_W := 64
TOP_H := 48
TOP_N := 3
$(BUILD)/tb_ravven_frontend/Vravven_frontend: $(RTL) tb_ravven_frontend.cpp tb_blob.h $(CORE_LIB)
	@mkdir -p $(BUILD)
	@verilator $(VFLAGS) --top-module ravven_frontend -Mdir $(BUILD)/tb_ravven_frontend \
	  -GWIDTH=$(TOP_W) -GHEIGHT=$(TOP_H) -GNUM_BUFFERS=$(TOP_N) -GSTRIDE_BYTES=$$(( $(TOP_W) * 8 )) \
	  -GBUFFER_BYTES=$$(( $(TOP_W) * $(TOP_H) * 8 + 4 * $(REGION) )) -GSEGMENT_CAPACITY=$(CAP) \
	  -CFLAGS "-std=c++17 -O2 -I$(ROOT)/include -DTB_WIDTH=$(TOP_W) -DTB_HEIGHT=$(TOP_H) -DTB_BUFFERS=$(TOP_N) -DTB_CAPACITY=$(CAP)" \
	  -LDFLAGS "$(CORE_LINK) -lpthread" \
	  $(RTL) $(abspath tb_ravven_frontend.cpp) -o Vravven_frontend > $(BUILD)/tb_ravven_frontend.build.log 2>&1 \
	  || { tail -40 $(BUILD)/tb_ravven_frontend.build.log; exit 1; }

# The top at the camera's layout (752 x 480, 4 buffers): the flight slice, the synthetic frames
# and adversarial frames through the whole core, words and lists.
VGA_W := 752
VGA_H := 480
$(BUILD)/tb_ravven_frontend_vga/Vravven_frontend: $(RTL) tb_ravven_frontend.cpp tb_blob.h $(CORE_LIB)
	@mkdir -p $(BUILD)
	@verilator $(VFLAGS) --top-module ravven_frontend -Mdir $(BUILD)/tb_ravven_frontend_vga \
	  -GWIDTH=$(VGA_W) -GHEIGHT=$(VGA_H) -GNUM_BUFFERS=4 -GSTRIDE_BYTES=$$(( $(VGA_W) * 8 )) \
	  -GBUFFER_BYTES=$$(( $(VGA_W) * $(VGA_H) * 8 + 4 * $(REGION) )) -GSEGMENT_CAPACITY=$(CAP) \
	  -CFLAGS "-std=c++17 -O2 -I$(ROOT)/include -DTB_WIDTH=$(VGA_W) -DTB_HEIGHT=$(VGA_H) -DTB_BUFFERS=4 -DTB_CAPACITY=$(CAP)" \
	  -LDFLAGS "$(CORE_LINK) -lpthread" \
	  $(RTL) $(abspath tb_ravven_frontend.cpp) -o Vravven_frontend > $(BUILD)/tb_ravven_frontend_vga.build.log 2>&1 \
	  || { tail -40 $(BUILD)/tb_ravven_frontend_vga.build.log; exit 1; }

# The segmenter (stage 5) alone, on adversarial planes and the planes of the frames below.
$(BUILD)/tb_segmenter/Vsegmenter: $(ROOT)/hw/rtl/segmenter.v tb_segmenter.cpp tb_blob.h $(CORE_LIB)
	@mkdir -p $(BUILD)
	@verilator $(VFLAGS) --top-module segmenter -Mdir $(BUILD)/tb_segmenter \
	  -CFLAGS "-std=c++17 -O2 -I$(ROOT)/include $(OPENCV_CFLAGS) $(OPENCV_DEF)" \
	  -LDFLAGS "$(CORE_LINK) $(OPENCV_LIBS) -lpthread" \
	  $(ROOT)/hw/rtl/segmenter.v $(abspath tb_segmenter.cpp) -o Vsegmenter > $(BUILD)/tb_segmenter.build.log 2>&1 \
	  || { tail -40 $(BUILD)/tb_segmenter.build.log; exit 1; }
SEG_ARGS ?= $(if $(FULL),--full) $(if $(filter 1,$(FRAMES)),--sequence $(FRAME_DIR)/flight) \
  --images $(IMAGES) $(if $(filter 1,$(FRAMES)),$(wildcard $(FRAME_DIR)/synth_*.pgm))

# The frame renderer (the flight scenario of ros_tools/ and the synthetic set of src/sim).
SIM_LIBS := $(if $(filter %.so,$(CORE_LIB)),$(dir $(CORE_LIB))libravven_tag_sim.a $(dir $(CORE_LIB))libravven_tag_backend.so $(CORE_LINK),\
  $(BUILD)/core/libravven_tag_sim.a $(BUILD)/core/libravven_tag_backend.a $(CORE_LINK))
$(BUILD)/dump_frames: dump_frames.cpp $(ROOT)/ros_tools/flight_scenario.cpp $(CORE_LIB)
	@$(if $(filter %.so,$(CORE_LIB)),,cmake --build $(BUILD)/core -j$(JOBS) --target ravven_tag_sim >> $(BUILD)/core.build.log 2>&1 || { tail -40 $(BUILD)/core.build.log; exit 1; })
	@g++ -std=c++17 -O2 -I$(ROOT)/include -I$(ROOT) -I/usr/include/eigen3 $(OPENCV_CFLAGS) \
	  dump_frames.cpp $(ROOT)/ros_tools/flight_scenario.cpp -o $@ $(SIM_LIBS) \
	  $(shell pkg-config --libs opencv4) -lapriltag -lyaml-cpp -lpthread

$(FRAME_DIR)/.done: $(BUILD)/dump_frames
	@rm -rf $(FRAME_DIR)
	@$(BUILD)/dump_frames $(FRAME_DIR) $(FLIGHT_FRAMES) $(SYNTH_FRAMES)
	@touch $@

# The testbenches; the second and third one's JUnit beside the first's.
run: $(BUILD)/tb_frontend_pixels/Vfrontend_pixels $(BUILD)/tb_ravven_frontend/Vravven_frontend $(BUILD)/tb_segmenter/Vsegmenter $(if $(filter 1,$(FRAMES)),$(FRAME_DIR)/.done $(BUILD)/tb_ravven_frontend_vga/Vravven_frontend)
	@$(if $(JUNIT),mkdir -p $(dir $(JUNIT)))
	$(BUILD)/tb_ravven_frontend/Vravven_frontend $(if $(JUNIT),--junit $(basename $(JUNIT))_top.xml)
	$(if $(filter 1,$(FRAMES)),$(BUILD)/tb_ravven_frontend_vga/Vravven_frontend $(if $(JUNIT),--junit $(basename $(JUNIT))_top_vga.xml) \
	  --frames $(sort $(wildcard $(FRAME_DIR)/flight/*.pgm)) $(wildcard $(FRAME_DIR)/synth_*.pgm))
	$(BUILD)/tb_frontend_pixels/Vfrontend_pixels $(TB_ARGS)
	$(BUILD)/tb_segmenter/Vsegmenter $(if $(JUNIT),--junit $(basename $(JUNIT))_segmenter.xml) $(SEG_ARGS)

clean:
	rm -rf $(BUILD)
