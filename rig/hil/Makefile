# Build the simavr-based emulator runner (see swrig_hil.c) into build/.
# Needs simavr's library, headers and parts library: rig/install-system-deps.sh.

CC      ?= cc
BUILD   := build
CFLAGS  ?= -O2 -g
CFLAGS  += -Wall -Wextra -Wno-unused-parameter -std=gnu11
# Debian installs the headers under /usr/include/simavr (and parts/); the source includes them
# as <simavr/...>, and simavr's own headers include each other without the prefix.
CPPFLAGS += -I/usr/include/simavr
LDLIBS  := -lsimavr -lelf -lutil -lpthread

.PHONY: all check-tools clean

all: check-tools $(BUILD)/swrig_hil

check-tools:
	@test -f /usr/include/simavr/sim_avr.h || { echo "error: simavr headers missing; run rig/install-system-deps.sh (libsimavr-dev)" >&2; exit 1; }

$(BUILD)/swrig_hil: swrig_hil.c
	@mkdir -p $(@D)
	$(CC) $(CPPFLAGS) $(CFLAGS) -o $@ $< $(LDFLAGS) $(LDLIBS)

clean:
	rm -rf $(BUILD)
