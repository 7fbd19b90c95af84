# triwave — the one Makefile.
#
# Layout (see docs/ARCHITECTURE.md):
#   format/      libtriwave: basis conventions (families, transforms, sphere domains) and the
#                container; depends on libzstd and libc only.  Built static and shared.
#   io/          image and mesh readers (OpenEXRCore, stb_image, PFM, OBJ, PLY); internal.
#   precompute/  twgen: tensor generator and scene bake (LAPACKE, Embree, OpenMP); internal.
#   solver/      twsolve: forward and inverse rendering (LAPACKE, OpenMP; never Embree).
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
PRE_OBJ      := $(call objs_of,$(call srcs_of,precompute))
SOL_OBJ      := $(call objs_of,$(call srcs_of,solver))
TEST_BIN     := $(patsubst tests/%.c,$(B)/tests/%,$(wildcard tests/test_*.c))
BENCH_BIN    := $(patsubst bench/%.c,$(B)/bench/%,$(wildcard bench/bench_*.c))
FUZZ_SRC     := $(wildcard fuzz/fuzz_*.c)

LIB_A        := $(B)/libtriwave.a
LIB_SO       := $(B)/libtriwave.so.$(VERSION)
IO_A         := $(B)/libtwio.a
PRE_A        := $(B)/libtwprecompute.a
SOL_A        := $(B)/libtwsolver.a
TOOLS        := $(B)/twgen $(B)/twsolve $(B)/twinfo
ALL_ARCHIVES := $(PRE_A) $(SOL_A) $(IO_A) $(LIB_A)
ALL_LIBS     := $(LIBS_EMBREE) $(LIBS_LAPACK) $(LIBS_IO) $(LIBS_FORMAT) $(OMP)

.PHONY: all deps check check-examples check-run demo bench bench-results asan fuzz install uninstall clean
.DEFAULT_GOAL := all
.SECONDARY:

all: deps $(LIB_A) $(LIB_SO) $(TOOLS) $(B)/triwave.pc

deps:
	@sh scripts/deps.sh build

# Every compilation waits for the dependency check (order-only: it never forces a rebuild).
$(FORMAT_OBJ) $(IO_OBJ) $(PRE_OBJ) $(SOL_OBJ) $(TEST_BIN:%=%.o) $(BENCH_BIN:%=%.o) \
  $(B)/format/twinfo_main.o $(B)/precompute/twgen_main.o $(B)/solver/twsolve_main.o: | deps

# ---- compilation ---------------------------------------------------------------------
$(B)/format/%.o: format/%.c
	@mkdir -p $(@D)
	$(CC) $(ALL_CFLAGS) -c $< -o $@

$(B)/io/%.o: io/%.c
	@mkdir -p $(@D)
	$(CC) $(ALL_CFLAGS) -c $< -o $@

$(B)/precompute/%.o: precompute/%.c
	@mkdir -p $(@D)
	$(CC) $(ALL_CFLAGS) $(OMP) -c $< -o $@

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

$(LIB_SO): $(FORMAT_OBJ)
	$(CC) -shared -Wl,-soname,libtriwave.so.$(SOVERSION) -o $@ $^ $(ALL_LDFLAGS) $(LIBS_FORMAT)
	ln -sf libtriwave.so.$(VERSION) $(B)/libtriwave.so.$(SOVERSION)
	ln -sf libtriwave.so.$(SOVERSION) $(B)/libtriwave.so

$(IO_A): $(IO_OBJ)
	@mkdir -p $(@D)
	rm -f $@ && ar rcs $@ $^

$(PRE_A): $(PRE_OBJ)
	@mkdir -p $(@D)
	rm -f $@ && ar rcs $@ $^

$(SOL_A): $(SOL_OBJ)
	@mkdir -p $(@D)
	rm -f $@ && ar rcs $@ $^

# ---- tools ---------------------------------------------------------------------------
$(B)/twinfo: $(B)/format/twinfo_main.o $(LIB_A)
	$(CC) -o $@ $^ $(ALL_LDFLAGS) $(LIBS_FORMAT)

$(B)/twgen: $(B)/precompute/twgen_main.o $(PRE_A) $(IO_A) $(LIB_A)
	$(CC) -o $@ $^ $(ALL_LDFLAGS) $(LIBS_EMBREE) $(LIBS_LAPACK) $(LIBS_IO) $(LIBS_FORMAT) $(OMP)

$(B)/twsolve: $(B)/solver/twsolve_main.o $(SOL_A) $(IO_A) $(LIB_A)
	$(CC) -o $@ $^ $(ALL_LDFLAGS) $(LIBS_LAPACK) $(LIBS_IO) $(LIBS_FORMAT) $(OMP)

$(B)/triwave.pc: Makefile
	@mkdir -p $(@D)
	printf '%s\n' 'prefix=$(PREFIX)' 'libdir=$(LIBDIR)' 'includedir=$(INCLUDEDIR)' '' \
	  'Name: triwave' 'Description: triple-product wavelet tensors: container and basis conventions' \
	  'Version: $(VERSION)' 'Libs: -L$${libdir} -ltriwave' 'Libs.private: $(LIBS_FORMAT)' \
	  'Cflags: -I$${includedir}' > $@

# ---- tests, benchmarks, fuzzing ------------------------------------------------------
$(B)/tests/%: $(B)/tests/%.o $(ALL_ARCHIVES)
	$(CC) -o $@ $< $(ALL_ARCHIVES) $(ALL_LDFLAGS) $(ALL_LIBS)

$(B)/bench/%: $(B)/bench/%.o $(ALL_ARCHIVES)
	$(CC) -o $@ $< $(ALL_ARCHIVES) $(ALL_LDFLAGS) $(ALL_LIBS)

# The examples run first so that the test tally is the last line of the output.
check: all $(TEST_BIN)
	@$(MAKE) --no-print-directory check-examples
	@B=$(B) sh scripts/run_tests.sh $(TEST_BIN)

# docs/examples/ compiled the way a user would: against a staged `make install` through
# pkg-config, then run on the golden Haar tensor (exact answer known).
STAGE := $(abspath $(B))/stage
check-examples: all
	@rm -rf $(STAGE)
	@$(MAKE) --no-print-directory install DESTDIR=$(STAGE) >/dev/null
	@PKG_CONFIG_SYSROOT_DIR=$(STAGE) PKG_CONFIG_LIBDIR=$(STAGE)$(PKGCONFIGDIR) \
	  sh -c '$(CC) -std=c11 -Wall -Wextra -Werror $(EXTRA_CFLAGS) docs/examples/triple_integral.c \
	  $$(pkg-config --cflags --libs triwave) -lm $(EXTRA_LDFLAGS) -o $(B)/examples_triple_integral'
	@LD_LIBRARY_PATH=$(STAGE)$(LIBDIR) $(B)/examples_triple_integral tests/data/golden/haar_L2.tw --check \
	  && echo "ok   docs/examples/triple_integral.c (pkg-config build against the staged install)"

demo: all
	@B=$(B) sh scripts/demo.sh

bench: all $(BENCH_BIN)
	@B=$(B) sh scripts/run_bench.sh $(BENCH_BIN)

# the headline numbers of docs/RESULTS.md: median and range over ROUNDS (5) runs, same-run
# ratios (scripts/bench_repeat.sh; SETS= picks some, e.g. SETS=forward-l6)
bench-results: all $(BENCH_BIN)
	@B=$(B) ROUNDS=$${ROUNDS:-5} sh scripts/bench_repeat.sh $(SETS)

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
	install -m 755 $(TOOLS) $(DESTDIR)$(BINDIR)/
	install -m 644 $(B)/triwave.pc $(DESTDIR)$(PKGCONFIGDIR)/

uninstall:
	rm -rf $(DESTDIR)$(INCLUDEDIR)/triwave
	rm -f $(DESTDIR)$(LIBDIR)/libtriwave.a $(DESTDIR)$(LIBDIR)/libtriwave.so*
	rm -f $(DESTDIR)$(BINDIR)/twgen $(DESTDIR)$(BINDIR)/twsolve $(DESTDIR)$(BINDIR)/twinfo
	rm -f $(DESTDIR)$(PKGCONFIGDIR)/triwave.pc

clean:
	rm -rf build build-asan build-fuzz

-include $(shell find $(B) -name '*.d' 2>/dev/null)
