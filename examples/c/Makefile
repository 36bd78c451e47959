# Build the C example against the output of `winglap export-c --out DIR`.
#
#   make EXPORT=DIR                          -> ./winglap_example
#   make -C examples/c EXPORT=DIR            (from the repository root: DIR relative to it)
#   make EXPORT=DIR OUT=/tmp/build           -> /tmp/build/winglap_example
#   make EXPORT=DIR CC=clang CFLAGS="-O2 -Wall -Werror"
#
# A relative EXPORT or OUT is taken from the directory make was started in (with -C too);
# the exported library (DIR/libwinglap.a) is built first with the same CC and CFLAGS.
ifeq ($(origin CC),default)
CC = gcc
endif
CFLAGS ?= -O2 -Wall -Werror
EXPORT ?= $(CURDIR)/../../build/winglap-c
OUT ?= $(CURDIR)

# the directory make was started in: $(PWD) is the caller's shell's (make -C does not change it);
# an EXPORT that is not there is looked for next to this Makefile
START := $(if $(PWD),$(PWD),$(CURDIR))
absolute = $(if $(filter /%,$(1)),$(1),$(abspath $(START)/$(1)))
EXPORT_DIR := $(if $(filter /%,$(EXPORT)),$(EXPORT),$(if $(wildcard $(START)/$(EXPORT)),$(abspath $(START)/$(EXPORT)),$(abspath $(CURDIR)/$(EXPORT))))
OUT_DIR := $(call absolute,$(OUT))

all: $(OUT_DIR)/winglap_example

$(OUT_DIR)/winglap_example: winglap_example.c $(EXPORT_DIR)/libwinglap.a $(EXPORT_DIR)/winglap.h
	$(CC) $(CFLAGS) -I$(EXPORT_DIR) -o $@ winglap_example.c $(EXPORT_DIR)/libwinglap.a -lm

$(EXPORT_DIR)/libwinglap.a: FORCE
	$(MAKE) -C $(EXPORT_DIR) libwinglap.a CC="$(CC)" CFLAGS="$(CFLAGS)"

clean:
	rm -f $(OUT_DIR)/winglap_example

FORCE:
.PHONY: all clean FORCE
