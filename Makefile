# triwave — the one Makefile.
#
# Layout (see docs/ARCHITECTURE.md):
#   format/      libtriwave: basis conventions (families, transforms, sphere domains) and the
#                container; depends on libzstd and libc only.  Built static and shared; the
#                shared library exports only tw_* (format/libtriwave.map, checked by make check).
#   cli/         libtwcli.a: what the tools share (flag parsing, progress bar, JSON strings,
#                clock); internal, never part of libtriwave.
#   io/          image and mesh readers (OpenEXRCore, stb_image, PFM, OBJ, PLY); internal.
#   precompute/  twgen: tensor generator and scene bake (LAPACKE, Embree, OpenMP); internal.
#   solver/      twsolve: forward rendering and inverse rendering by refinement (LAPACKE,
#                OpenMP; never Embree).
#   tests/       one program per module (tests/test_*.c), run by `make check`.
#   bench/       benchmarks (bench/bench_*.c), run by `make bench`.
#   fuzz/        libFuzzer harnesses (fuzz/fuzz_*.c), run by `make fuzz`.
# Files named *_main.c are tool entry points; every other .c file in a folder goes into
# that folder's library, so adding a source file needs no edit here.

VERSION      := 0.1.0
SOVERSION    := 0
PREFIX       ?= /usr/local
DESTDIR      ?=
BINDIR       ?= $(PREFIX)/bin
LIBDIR       ?= $(PREFIX)/lib
INCLUDEDIR   ?= $(PREFIX)/include
PKGCONFIGDIR ?= $(LIBDIR)/pkgconfig
DATADIR      ?= $(PREFIX)/share/triwave
PYTHONDIR    ?= $(PREFIX)/lib/python3/dist-packages

B            ?= build
CC           ?= cc
CFLAGS       ?= -O2 -g
WARN         := -Wall -Wextra -Wshadow -Wstrict-prototypes -Wmissing-prototypes -Wvla -Wformat=2
ifeq ($(CI),true)
WARN         += -Werror
endif
BASE_CFLAGS  := -std=c11 -D_XOPEN_SOURCE=700 $(WARN) -fPIC -fvisibility=hidden \
                -Iinclude -I. -isystem /usr/include/OpenEXR -MMD -MP
OMP          := -fopenmp
ALL_CFLAGS    = $(BASE_CFLAGS) $(CFLAGS) $(EXTRA_CFLAGS)
ALL_LDFLAGS   = $(LDFLAGS) $(EXTRA_LDFLAGS)

LIBS_FORMAT  := -lzstd -lpthread -lm
LIBS_IO      := -lOpenEXRCore-3_1 -lOpenEXR-3_1
LIBS_LAPACK  := -llapacke -lopenblas
LIBS_EMBREE  := -lembree3

srcs_of       = $(filter-out %_main.c,$(wildcard $(1)/*.c $(1)/*/*.c))
objs_of       = $(patsubst %.c,$(B)/%.o,$(1))

FORMAT_OBJ   := $(call objs_of,$(call srcs_of,format))
IO_OBJ       := $(call objs_of,$(call srcs_of,io))
CLI_OBJ      := $(call objs_of,$(call srcs_of,cli))
PRE_OBJ      := $(call objs_of,$(call srcs_of,precompute))
SOL_OBJ      := $(call objs_of,$(call srcs_of,solver))
TEST_BIN     := $(patsubst tests/%.c,$(B)/tests/%,$(wildcard tests/test_*.c))
BENCH_BIN    := $(patsubst bench/%.c,$(B)/bench/%,$(wildcard bench/bench_*.c))
FUZZ_SRC     := $(wildcard fuzz/fuzz_*.c)
PY_TEST      := python/tests/test_python

LIB_A        := $(B)/libtriwave.a
LIB_SO       := $(B)/libtriwave.so.$(VERSION)
IO_A         := $(B)/libtwio.a
CLI_A        := $(B)/libtwcli.a
LIB_MAP      := format/libtriwave.map
# The public solver API (render.h, refine.h) is its own library: it needs LAPACK, OpenMP and
# OpenEXR, which libtriwave's users must not inherit.  It carries a private copy of the
# format and io code (hidden), takes file paths and arrays, and exports only its own names.
SOLVER_HDRS  := $(wildcard include/triwave/render.h include/triwave/refine.h)
FORMAT_HDRS  := $(filter-out $(SOLVER_HDRS),$(wildcard include/triwave/*.h))
SOLVER_SO    := $(B)/libtriwave-solver.so.$(VERSION)
SOLVER_MAP   := solver/libtriwave-solver.map
SOLVER_SO_OBJ := $(filter-out $(B)/solver/cli/%,$(SOL_OBJ)) $(IO_OBJ) $(FORMAT_OBJ)
PRE_A        := $(B)/libtwprecompute.a
SOL_A        := $(B)/libtwsolver.a
TOOLS        := $(B)/twgen $(B)/twsolve $(B)/twinfo
ALL_ARCHIVES := $(PRE_A) $(SOL_A) $(IO_A) $(CLI_A) $(LIB_A)
ALL_LIBS     := $(LIBS_EMBREE) $(LIBS_LAPACK) $(LIBS_IO) $(LIBS_FORMAT) $(OMP)

.PHONY: all deps check check-exports check-portable check-examples check-run demo bench bench-results bench-refine bench-refine-small bench-columns data bench-subset stability asan fuzz install uninstall clean
.DEFAULT_GOAL := all
.SECONDARY:

all: deps $(LIB_A) $(LIB_SO) $(SOLVER_SO) $(TOOLS) $(B)/triwave.pc $(B)/triwave-solver.pc

deps:
	@sh scripts/deps.sh build

# Every compilation waits for the dependency check (order-only: it never forces a rebuild).
$(FORMAT_OBJ) $(CLI_OBJ) $(IO_OBJ) $(PRE_OBJ) $(SOL_OBJ) $(TEST_BIN:%=%.o) $(BENCH_BIN:%=%.o) \
  $(B)/format/twinfo_main.o $(B)/precompute/twgen_main.o $(B)/solver/twsolve_main.o: | deps

# ---- compilation ---------------------------------------------------------------------
$(B)/format/%.o: format/%.c
	@mkdir -p $(@D)
	$(CC) $(ALL_CFLAGS) -c $< -o $@

$(B)/cli/%.o: cli/%.c
	@mkdir -p $(@D)
	$(CC) $(ALL_CFLAGS) -c $< -o $@

$(B)/io/%.o: io/%.c
	@mkdir -p $(@D)
	$(CC) $(ALL_CFLAGS) -c $< -o $@

$(B)/precompute/%.o: precompute/%.c
	@mkdir -p $(@D)
	$(CC) $(ALL_CFLAGS) $(OMP) -c $< -o $@

# The installed data directory (the MERL fit table) is compiled into its lookup, and the
# install paths into triwave.pc; the stamp file changes, and both are rebuilt, whenever one
# of PREFIX LIBDIR INCLUDEDIR DATADIR does.
DIRS_STAMP := $(B)/install-dirs.txt
DIRS_NOW   := $(PREFIX) $(LIBDIR) $(INCLUDEDIR) $(DATADIR)
$(shell mkdir -p $(B) && (echo '$(DIRS_NOW)' | cmp -s - $(DIRS_STAMP) || echo '$(DIRS_NOW)' > $(DIRS_STAMP)))
$(B)/precompute/cli/merl_table.o: EXTRA_CFLAGS += -DTW_DATADIR='"$(DATADIR)"'
$(B)/precompute/cli/merl_table.o: $(DIRS_STAMP)

$(B)/solver/%.o: solver/%.c
	@mkdir -p $(@D)
	$(CC) $(ALL_CFLAGS) $(OMP) -c $< -o $@

$(B)/tests/%.o: tests/%.c
	@mkdir -p $(@D)
	$(CC) $(ALL_CFLAGS) $(OMP) -c $< -o $@

$(B)/bench/%.o: bench/%.c
	@mkdir -p $(@D)
	$(CC) $(ALL_CFLAGS) $(OMP) -c $< -o $@

# ---- libraries -----------------------------------------------------------------------
$(LIB_A): $(FORMAT_OBJ)
	@mkdir -p $(@D)
	rm -f $@ && ar rcs $@ $^

# Only tw_* symbols leave the shared library (-fvisibility=hidden plus the version script), and
# it links with --no-undefined: format/ needs nothing beyond libzstd, pthreads, libm and libc.
$(LIB_SO): $(FORMAT_OBJ) $(LIB_MAP)
	$(CC) -shared -Wl,-soname,libtriwave.so.$(SOVERSION) -Wl,--version-script=$(LIB_MAP) \
	  -Wl,--no-undefined -o $@ $(FORMAT_OBJ) $(ALL_LDFLAGS) $(LIBS_FORMAT)
	ln -sf libtriwave.so.$(VERSION) $(B)/libtriwave.so.$(SOVERSION)
	ln -sf libtriwave.so.$(SOVERSION) $(B)/libtriwave.so

# Links with --no-undefined too: everything it needs is named here.
$(SOLVER_SO): $(SOLVER_SO_OBJ) $(SOLVER_MAP)
	$(CC) -shared -Wl,-soname,libtriwave-solver.so.$(SOVERSION) -Wl,--version-script=$(SOLVER_MAP) \
	  -Wl,--no-undefined -o $@ $(SOLVER_SO_OBJ) $(ALL_LDFLAGS) $(OMP) $(LIBS_LAPACK) $(LIBS_IO) $(LIBS_FORMAT)
	ln -sf libtriwave-solver.so.$(VERSION) $(B)/libtriwave-solver.so.$(SOVERSION)
	ln -sf libtriwave-solver.so.$(SOVERSION) $(B)/libtriwave-solver.so

$(IO_A): $(IO_OBJ)
	@mkdir -p $(@D)
	rm -f $@ && ar rcs $@ $^

$(CLI_A): $(CLI_OBJ)
	@mkdir -p $(@D)
	rm -f $@ && ar rcs $@ $^

$(PRE_A): $(PRE_OBJ)
	@mkdir -p $(@D)
	rm -f $@ && ar rcs $@ $^

$(SOL_A): $(SOL_OBJ)
	@mkdir -p $(@D)
	rm -f $@ && ar rcs $@ $^

# ---- tools ---------------------------------------------------------------------------
$(B)/twinfo: $(B)/format/twinfo_main.o $(CLI_A) $(LIB_A)
	$(CC) -o $@ $^ $(ALL_LDFLAGS) $(LIBS_FORMAT)

$(B)/twgen: $(B)/precompute/twgen_main.o $(PRE_A) $(SOL_A) $(IO_A) $(CLI_A) $(LIB_A)
	$(CC) -o $@ $^ $(ALL_LDFLAGS) $(LIBS_EMBREE) $(LIBS_LAPACK) $(LIBS_IO) $(LIBS_FORMAT) $(OMP)

$(B)/twsolve: $(B)/solver/twsolve_main.o $(SOL_A) $(IO_A) $(CLI_A) $(LIB_A)
	$(CC) -o $@ $^ $(ALL_LDFLAGS) $(LIBS_LAPACK) $(LIBS_IO) $(LIBS_FORMAT) $(OMP)

$(B)/triwave.pc: Makefile $(DIRS_STAMP)
	@mkdir -p $(@D)
	printf '%s\n' 'prefix=$(PREFIX)' 'libdir=$(LIBDIR)' 'includedir=$(INCLUDEDIR)' '' \
	  'Name: triwave' 'Description: triple-product wavelet tensors: container and basis conventions' \
	  'Version: $(VERSION)' 'Libs: -L$${libdir} -ltriwave' 'Libs.private: $(LIBS_FORMAT)' \
	  'Cflags: -I$${includedir}' > $@

$(B)/triwave-solver.pc: Makefile $(DIRS_STAMP)
	@mkdir -p $(@D)
	printf '%s\n' 'prefix=$(PREFIX)' 'libdir=$(LIBDIR)' 'includedir=$(INCLUDEDIR)' '' \
	  'Name: triwave-solver' 'Description: triwave forward rendering and light recovery (render.h, refine.h)' \
	  'Version: $(VERSION)' 'Requires: triwave' 'Libs: -L$${libdir} -ltriwave-solver' \
	  'Libs.private: $(OMP) $(LIBS_LAPACK) $(LIBS_IO) $(LIBS_FORMAT)' 'Cflags: -I$${includedir}' > $@

# ---- tests, benchmarks, fuzzing ------------------------------------------------------
$(B)/tests/%: $(B)/tests/%.o $(ALL_ARCHIVES)
	$(CC) -o $@ $< $(ALL_ARCHIVES) $(ALL_LDFLAGS) $(ALL_LIBS)

$(B)/bench/%: $(B)/bench/%.o $(ALL_ARCHIVES)
	$(CC) -o $@ $< $(ALL_ARCHIVES) $(ALL_LDFLAGS) $(ALL_LIBS)

# The examples run first so that the test tally is the last line of the output.
check: all $(TEST_BIN)
	@sh scripts/deps.sh check
	@$(MAKE) --no-print-directory check-exports
	@$(MAKE) --no-print-directory check-examples
	@B=$(B) sh scripts/run_tests.sh $(TEST_BIN) $(PY_TEST)

# The shared library exports exactly the TW_API functions of the headers; the check must also
# refuse a header that declares a function the library lacks (so it is known to bite).
check-exports: $(LIB_SO) $(SOLVER_SO)
	@sh scripts/check_exports.sh $(LIB_SO) $(FORMAT_HDRS)
	@: > $(B)/exports_none.h
	@sh scripts/check_exports.sh $(SOLVER_SO) $(SOLVER_HDRS) $(B)/exports_none.h
	@printf '%s\n' 'TW_API int tw_exports_probe_absent(void);' > $(B)/exports_probe.h
	@if sh scripts/check_exports.sh $(LIB_SO) $(FORMAT_HDRS) $(B)/exports_probe.h \
	  >/dev/null 2>&1; then echo "FAIL check_exports.sh accepted an absent TW_API function"; \
	  exit 1; fi
	@if nm $(LIB_SO) | grep -E ' (tw_cli_|tw_progress_)'; then \
	  echo "FAIL libtriwave.so contains the CLI helpers above (they belong in libtwcli.a)"; \
	  exit 1; fi
	@if nm -D --defined-only $(LIB_SO) | grep -E ' tw_now_'; then \
	  echo "FAIL libtriwave.so exports its internal clock above"; exit 1; fi

# The same test programs as on another x86-64 CPU: every dispatched kernel portable
# (TW_KERNELS=portable), another OpenBLAS core type, glibc's libm without AVX2/FMA
# (scripts/run_tests.sh --portable says which).
check-portable: all $(TEST_BIN)
	@sh scripts/deps.sh check
	@B=$(B) sh scripts/run_tests.sh --portable $(TEST_BIN) $(PY_TEST)

# docs/examples/ compiled the way a user would: against a staged `make install` through
# pkg-config, then run: triple_integral on the golden Haar tensor (exact answer known),
# relight on a scene baked from the golden mesh, its floats compared with twsolve render's;
# recover on 3 views of data/demo/demo.obj rendered by the reference path (view 2 held out,
# error bounded).
STAGE := $(abspath $(B))/stage
check-examples: all
	@rm -rf $(STAGE)
	@$(MAKE) --no-print-directory install DESTDIR=$(STAGE) >/dev/null
	@PKG_CONFIG_SYSROOT_DIR=$(STAGE) PKG_CONFIG_LIBDIR=$(STAGE)$(PKGCONFIGDIR) \
	  sh -c '$(CC) -std=c11 -Wall -Wextra -Werror $(EXTRA_CFLAGS) docs/examples/triple_integral.c \
	  $$(pkg-config --cflags --libs triwave) -lm $(EXTRA_LDFLAGS) -o $(B)/examples_triple_integral'
	@LD_LIBRARY_PATH=$(STAGE)$(LIBDIR) $(B)/examples_triple_integral tests/data/golden/haar_L2.tw --check \
	  && echo "ok   docs/examples/triple_integral.c (pkg-config build against the staged install)"
	@PKG_CONFIG_SYSROOT_DIR=$(STAGE) PKG_CONFIG_LIBDIR=$(STAGE)$(PKGCONFIGDIR) \
	  sh -c '$(CC) -std=c11 -Wall -Wextra -Werror $(EXTRA_CFLAGS) docs/examples/relight.c \
	  $$(pkg-config --cflags --libs triwave-solver) -lm $(EXTRA_LDFLAGS) -o $(B)/examples_relight'
	@$(B)/twgen scene tests/data/golden/scene_v1_0_mesh.obj -o $(B)/examples_relight.tws --res 4 \
	  --reference-level 3 --rays-per-texel 4 --family-v haar --family-rho haar --brdf ggx:0.3 \
	  --camera 0.4,1.5,2.5:0,0.3,0:0,1,0:40 --seed 11 --threads 1 -q
	@$(B)/twsolve render --scene $(B)/examples_relight.tws --light data/demo/studio_small_03_256.hdr \
	  --vertices $(B)/examples_relight.ply -q
	@LD_LIBRARY_PATH=$(STAGE)$(LIBDIR) $(B)/examples_relight $(B)/examples_relight.tws \
	  data/demo/studio_small_03_256.hdr --image $(B)/examples_relight.pfm > $(B)/examples_relight.txt \
	  2>$(B)/examples_relight.log
	@sed '1,/^end_header/d' $(B)/examples_relight.ply | awk 'NF == 6 { print $$4, $$5, $$6 }' \
	  | cmp -s - $(B)/examples_relight.txt && test -s $(B)/examples_relight.txt \
	  && test -s $(B)/examples_relight.pfm \
	  && echo "ok   docs/examples/relight.c (pkg-config build; the same floats as twsolve render)" \
	  || { echo "FAIL docs/examples/relight.c: its output differs from twsolve render's PLY"; exit 1; }
	@$(B)/twgen scene data/demo/demo.obj --domain cube --res 4 --family-v haar --family-rho haar --brdf ggx:0.3 --camera 1.039,4.828,5.222:0,1.1,0 --camera 5.286,2.451,3.532:0,1.1,0 --camera 5.222,4.828,-1.039:0,1.1,0 --rays-per-texel 4 --reference-level 3 --threads 2 -q -o $(B)/examples_recover.tws
	@for v in 0 1 2; do $(B)/twsolve render --path reference --scene $(B)/examples_recover.tws --light data/demo/studio_small_03_256.hdr --view $$v --width 64 --height 64 --noise 0.01:$$v --threads 2 -q -o $(B)/examples_recover_v$$v.exr || exit 1; done
	@PKG_CONFIG_SYSROOT_DIR=$(STAGE) PKG_CONFIG_LIBDIR=$(STAGE)$(PKGCONFIGDIR) sh -c '$(CC) -std=c11 -Wall -Wextra -Werror $(EXTRA_CFLAGS) docs/examples/recover.c $$(pkg-config --cflags --libs triwave-solver) $(EXTRA_LDFLAGS) -o $(B)/examples_recover'
	@LD_LIBRARY_PATH=$(STAGE)$(LIBDIR) $(B)/examples_recover --held-out 2 --check 0.3 $(B)/examples_recover.tws 64 $(B)/examples_recover.pfm $(B)/examples_recover_v0.exr $(B)/examples_recover_v1.exr $(B)/examples_recover_v2.exr >/dev/null && echo "ok   docs/examples/recover.c (pkg-config build against the staged install, held-out error <= 0.3)"

demo: all
	@B=$(B) sh scripts/demo.sh

bench: all $(BENCH_BIN)
	@B=$(B) sh scripts/run_bench.sh $(BENCH_BIN)

# The inverse-rendering sweep of docs/RESULTS.md "Inverse rendering" (not part of check):
# the bunny and the dragon under three maps at 0, 1 and 5 % noise, rank / full / tikhonov on
# three family sets, with Figure 1; the bunny under grace at 1 % with all five methods; then
# images as observations (scripts/bench_pixels.sh: the pixel model against PLYs on the
# 36k-vertex bunny); then refining from twgen observe photographs, the 2.5k and the 36k
# bunny (scripts/bench_observe_refine.sh, shipped data only).
# Data paths are below data/bench/ (scripts/data_lib.sh: $$TW_SHARED_DATA, data/bench/,
# ../shared/data); the meshes and studio.exr are shipped, grace and uffizi come from
# `make data`.  bench-refine-small needs only the shipped files: the bunny under studio.exr
# (a few minutes on the shared 2 cores), then its rows set against the recorded ones
# (docs/results/refine-bunny2503-L3.csv; a disagreement is reported, not fatal).
BRF_MESH := meshes/stanford
BRF_RECORDED := docs/results/refine-bunny2503-L3.csv
bench-refine: all
	@B=$(B) METHODS=data,rank,full,tikhonov MESHES=$(BRF_MESH)/bunny_probulator_2503v.obj \
	  sh scripts/bench_refine.sh $(B)/bench-refine
	@B=$(B) METHODS=data,rank,full,tikhonov FIGURE=0 MESHES=$(BRF_MESH)/dragon_vrip_res4.ply \
	  sh scripts/bench_refine.sh $(B)/bench-refine
	@B=$(B) NOISE=0.01 FIGURE=0 MESHES=$(BRF_MESH)/bunny_probulator_2503v.obj \
	  LIGHTS=envmaps/pbrt_v2/grace_latlong.exr \
	  sh scripts/bench_refine.sh $(B)/bench-refine-methods
	@B=$(B) sh scripts/bench_pixels.sh $(B)/bench-pixels
	@B=$(B) sh scripts/bench_observe_refine.sh $(B)/bench-observe-refine
	@B=$(B) MESH=$(BRF_MESH)/stanford-bunny_35947v.obj \
	  sh scripts/bench_observe_refine.sh $(B)/bench-observe-refine-36k

bench-refine-small: all
	@B=$(B) METHODS=data,rank,full,tikhonov FIGURE=0 MESHES=$(BRF_MESH)/bunny_probulator_2503v.obj \
	  LIGHTS=envmaps/blender_studiolights/studio.exr \
	  sh scripts/bench_refine.sh $(B)/bench-refine-small
	-@sh scripts/bench_refine_compare.sh $(B)/bench-refine-small/refine-bunny_probulator_2503v.csv \
	  $(BRF_RECORDED)

# the bench files not shipped (data/bench/FETCH.txt), from their public sources, SHA-256
# checked (scripts/fetch_data.sh; needs network access)
data:
	@sh scripts/fetch_data.sh

# every column of the light's system at 6×32×32 with unbudgeted rows, three ways, and the
# haar-V/coif2 refinement against Haar end to end (docs/RESULTS.md; needs ../shared/data)
bench-columns: all $(B)/bench/bench_columns
	@B=$(B) sh scripts/bench_columns.sh $(B)/bench-columns

# the headline numbers of docs/RESULTS.md: median and range over ROUNDS (5) runs, same-run
# ratios (scripts/bench_repeat.sh; SETS= picks some, e.g. SETS=forward-l6)
bench-results: all $(BENCH_BIN)
	@B=$(B) ROUNDS=$${ROUNDS:-5} sh scripts/bench_repeat.sh $(SETS)

# twgen subset against the full tensor (docs/RESULTS.md "Subsets"; needs ../shared/data)
bench-subset: all
	@B=$(B) ROUNDS=$${ROUNDS:-5} sh scripts/bench_subset.sh

# the stiff and extreme cases (scripts/stability.sh runs scripts/stability/*.sh and
# writes docs/results/stability.md; exit 1 on any FAIL row; about 15 minutes)
stability: all
	@B=$(B) sh scripts/stability.sh

asan:
	$(MAKE) B=build-asan CFLAGS="-O1 -g -fno-omit-frame-pointer" \
	  EXTRA_CFLAGS="-fsanitize=address,undefined -fno-sanitize-recover=undefined" \
	  EXTRA_LDFLAGS="-fsanitize=address,undefined" check

FUZZ_SECONDS ?= 60
fuzz:
	@sh scripts/deps.sh fuzz
	@B=$(B) FUZZ_SECONDS=$(FUZZ_SECONDS) sh scripts/run_fuzz.sh $(FUZZ_SRC)

# ---- install -------------------------------------------------------------------------
install: all
	install -d $(DESTDIR)$(BINDIR) $(DESTDIR)$(LIBDIR) $(DESTDIR)$(INCLUDEDIR)/triwave $(DESTDIR)$(PKGCONFIGDIR)
	install -m 644 include/triwave/*.h $(DESTDIR)$(INCLUDEDIR)/triwave/
	install -m 644 $(LIB_A) $(DESTDIR)$(LIBDIR)/
	install -m 755 $(LIB_SO) $(DESTDIR)$(LIBDIR)/
	ln -sf libtriwave.so.$(VERSION) $(DESTDIR)$(LIBDIR)/libtriwave.so.$(SOVERSION)
	ln -sf libtriwave.so.$(SOVERSION) $(DESTDIR)$(LIBDIR)/libtriwave.so
	install -m 755 $(SOLVER_SO) $(DESTDIR)$(LIBDIR)/
	ln -sf libtriwave-solver.so.$(VERSION) $(DESTDIR)$(LIBDIR)/libtriwave-solver.so.$(SOVERSION)
	ln -sf libtriwave-solver.so.$(SOVERSION) $(DESTDIR)$(LIBDIR)/libtriwave-solver.so
	install -m 755 $(TOOLS) $(DESTDIR)$(BINDIR)/
	install -m 644 $(B)/triwave.pc $(B)/triwave-solver.pc $(DESTDIR)$(PKGCONFIGDIR)/
	install -d $(DESTDIR)$(DATADIR)/brdf
	install -m 644 data/brdf/merl_abc_fits.csv data/brdf/README.md $(DESTDIR)$(DATADIR)/brdf/
	install -d $(DESTDIR)$(PYTHONDIR)/triwave
	install -m 644 python/triwave/*.py $(DESTDIR)$(PYTHONDIR)/triwave/
	printf '%s\n' '"""Written by make install: where libtriwave.so.0 was installed."""' \
	  'LIBDIR = "$(LIBDIR)"' > $(DESTDIR)$(PYTHONDIR)/triwave/_install.py
	@echo "Python module: $(DESTDIR)$(PYTHONDIR)/triwave (if $(PYTHONDIR) is not on sys.path:" \
	  "PYTHONPATH=$(PYTHONDIR), or a .pth file naming it in site-packages)"

uninstall:
	rm -rf $(DESTDIR)$(INCLUDEDIR)/triwave
	rm -f $(DESTDIR)$(LIBDIR)/libtriwave.a $(DESTDIR)$(LIBDIR)/libtriwave.so*
	rm -f $(DESTDIR)$(LIBDIR)/libtriwave-solver.so*
	rm -f $(DESTDIR)$(BINDIR)/twgen $(DESTDIR)$(BINDIR)/twsolve $(DESTDIR)$(BINDIR)/twinfo
	rm -f $(DESTDIR)$(PKGCONFIGDIR)/triwave.pc $(DESTDIR)$(PKGCONFIGDIR)/triwave-solver.pc
	rm -rf $(DESTDIR)$(DATADIR)
	rm -rf $(DESTDIR)$(PYTHONDIR)/triwave

clean:
	rm -rf build build-asan build-fuzz

-include $(shell find $(B) -name '*.d' 2>/dev/null)
