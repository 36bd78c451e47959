# Build the C example against the output of `winglap export-c --out DIR`.
#
#   make EXPORT=/abs/path/to/DIR            -> ./winglap_example
#   make EXPORT=DIR OUT=/tmp/build          -> /tmp/build/winglap_example
#   make EXPORT=DIR CC=clang CFLAGS="-O2 -Wall -Werror"
#
# The exported library (DIR/libwinglap.a) is built first with the same CC and CFLAGS.
ifeq ($(origin CC),default)
CC = gcc
endif
CFLAGS ?= -O2 -Wall -Werror
EXPORT ?= ../../build/winglap-c
OUT ?= .

all: $(OUT)/winglap_example

$(OUT)/winglap_example: winglap_example.c $(EXPORT)/libwinglap.a $(EXPORT)/winglap.h
	$(CC) $(CFLAGS) -I$(EXPORT) -o $@ winglap_example.c $(EXPORT)/libwinglap.a -lm

$(EXPORT)/libwinglap.a: FORCE
	$(MAKE) -C $(EXPORT) libwinglap.a CC="$(CC)" CFLAGS="$(CFLAGS)"

clean:
	rm -f $(OUT)/winglap_example

FORCE:
.PHONY: all clean FORCE
