/*
 * swrig_hil: run the softwrist rig firmware in simavr with UART0 on a pseudo-terminal and the
 * stepper pins observed, for hardware-in-the-loop tests without hardware.
 *
 *   swrig_hil [-m MCU] [-f HZ] [-t LIMIT_S] [-r] [-i IDLE_MS] FIRMWARE.elf|FIRMWARE.hex
 *
 *   -m  MCU name (default atmega328p; an ELF with a .mmcu section overrides it)
 *   -f  CPU clock in Hz (default 16000000)
 *   -t  hard wall-clock limit in seconds (default 60); the runner exits when it is reached
 *   -r  throttle the simulation to real time (never run ahead of the wall clock)
 *   -i  step idle threshold in ms of simulated time for STEPSTOP events (default 20)
 *
 * stdout is line-oriented; the lines meant for programs start with an upper-case keyword
 * (simavr prints other lines too, which readers should ignore):
 *
 *   PTY <path>                         pseudo-terminal wired to UART0 (printed once, first)
 *   FRAME <t_us> <n>                   the firmware's frame strobe (D9) toggled: a valid frame
 *   STEPSTART <t_us>                   first step pulse after an idle period
 *   STEPSTOP <t_us> <p0> <p1> <p2> <p3> no pulse for IDLE_MS; t_us is the LAST rising edge,
 *                                      p* are signed step counts (rising edges, sign from DIR)
 *   DRIVERS <t_us> <0|1>               the drivers' ENABLE line (D8, active low): 1 = enabled
 *   RXFRAME <t_us>                     the host's bytes up to a delimiter entered UART0 (t_us:
 *                                      the first of them; the UART then delivers them at its
 *                                      baud rate, so wire time is simulated)
 *   TXFRAME <t_us>                     the firmware sent a delimiter (a reply is complete)
 *   RESET <t_us>                       the MCU was reset (stdin command RESET, see below)
 *   IOFF <cycles> <t_us> <pc>          longest stretch with interrupts disabled (SREG I clear)
 *                                      since 50 ms after reset, when it ended and the flash
 *                                      byte address where it began; printed on
 *                                      the stdin command IOFF and before EXIT
 *   EXIT <reason> <t_us> <p0> <p1> <p2> <p3>
 *
 * stdin takes line commands: RESET resets the MCU as an Uno's DTR line does when a host opens
 * the port (the firmware's step counts restart from 0; the motors, i.e. the pin counts here,
 * stay where they are); IOFF prints the IOFF line now.
 *
 * Times are simulated microseconds since reset (cycle count / clock), so they are exact with
 * respect to the firmware regardless of how fast the host runs the simulation.
 */
#define _GNU_SOURCE
#include <errno.h>
#include <fcntl.h>
#include <poll.h>
#include <getopt.h>
#include <signal.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include <simavr/avr_ioport.h>
#include <simavr/sim_avr.h>
#include <simavr/sim_elf.h>
#include <simavr/sim_hex.h>
#include <simavr/sim_irq.h>
#include <simavr/avr_uart.h>
#include <termios.h>

/* Pinout of rig/firmware/softwrist_fw/softwrist_fw.ino (CNC shield V3 on an Uno). */
typedef struct {
	char step_port, dir_port;
	int step_bit, dir_bit;
} motor_pins_t;

static const motor_pins_t PINS[4] = {
	{'D', 'D', 2, 5},
	{'D', 'D', 3, 6},
	{'D', 'D', 4, 7},
	{'B', 'B', 4, 5},
};
#define STROBE_PORT 'B'
#define STROBE_BIT 1
#define ENABLE_PORT 'B'
#define ENABLE_BIT 0
/* Interrupt-off stretches are measured from this long after reset (setup() runs with
 * interrupts off while the core initialises). */
#define IOFF_SETTLE_S 0.05

typedef struct {
	int step_level, dir_level;
	int32_t position;
} motor_state_t;

static avr_t *g_avr;
static motor_state_t g_motor[4];
static int g_strobe_level;
static unsigned long g_frames;
static int g_stepping;
static avr_cycle_count_t g_last_step_cycle;
static volatile sig_atomic_t g_signal;
static int g_enable_level = -1;
static avr_cycle_count_t g_reset_cycle;
static avr_cycle_count_t g_ioff_start, g_ioff_max, g_ioff_max_end;
static uint32_t g_ioff_pc, g_ioff_max_pc; /* byte address where the worst stretch began */

static double t_us(avr_cycle_count_t cycle)
{
	return (double)cycle * 1e6 / (double)g_avr->frequency;
}

static void step_hook(struct avr_irq_t *irq, uint32_t value, void *param)
{
	(void)irq;
	motor_state_t *m = param;
	int rising = value && !m->step_level;
	m->step_level = value != 0;
	if (!rising)
		return;
	/* The driver samples DIR at the rising STEP edge; high DIR = positive direction. */
	m->position += m->dir_level ? 1 : -1;
	g_last_step_cycle = g_avr->cycle;
	if (!g_stepping) {
		g_stepping = 1;
		printf("STEPSTART %.1f\n", t_us(g_avr->cycle));
	}
}

static void dir_hook(struct avr_irq_t *irq, uint32_t value, void *param)
{
	(void)irq;
	((motor_state_t *)param)->dir_level = value != 0;
}

static void strobe_hook(struct avr_irq_t *irq, uint32_t value, void *param)
{
	(void)irq;
	(void)param;
	int level = value != 0;
	if (level == g_strobe_level)
		return;
	g_strobe_level = level;
	g_frames++;
	printf("FRAME %.1f %lu\n", t_us(g_avr->cycle), g_frames);
}

static void enable_hook(struct avr_irq_t *irq, uint32_t value, void *param)
{
	(void)irq;
	(void)param;
	int level = value != 0;
	if (level == g_enable_level)
		return;
	g_enable_level = level;
	printf("DRIVERS %.1f %d\n", t_us(g_avr->cycle), !level);
}

static void print_ioff(void)
{
	printf("IOFF %llu %.1f 0x%x\n", (unsigned long long)g_ioff_max, t_us(g_ioff_max_end),
	       g_ioff_max_pc);
}

/* Line commands on stdin (non-blocking), polled once per simulated millisecond. */
static void poll_stdin(void)
{
	static char line[64];
	static size_t n;
	char c;
	while (read(STDIN_FILENO, &c, 1) == 1) {
		if (c != '\n') {
			if (n < sizeof line - 1)
				line[n++] = c;
			continue;
		}
		line[n] = 0;
		n = 0;
		if (strcmp(line, "RESET") == 0) {
			avr_reset(g_avr);
			g_reset_cycle = g_avr->cycle;
			g_ioff_start = 0;
			printf("RESET %.1f\n", t_us(g_avr->cycle));
		} else if (strcmp(line, "IOFF") == 0) {
			print_ioff();
		}
	}
}

/* ---- UART0 <-> pseudo-terminal bridge ----------------------------------------------------
 * Our own, polled from the run loop (every BRIDGE_POLL_US of simulated time), instead of
 * simavr's uart_pty part: that one forwards host bytes from a thread that waits for the UART's
 * XON, and stopped forwarding once more than 64 bytes queued without a reply. Here host bytes
 * wait in the pty until the UART's input FIFO has room (XON seen, no XOFF since), then go in
 * one at a time; firmware bytes go out through a ring buffer and non-blocking writes. */
#define BRIDGE_POLL_US 100
static int g_pty_master = -1, g_pty_slave = -1;
static avr_irq_t *g_uart_in;
static volatile int g_uart_xoff;
static uint8_t g_tx_ring[1 << 14];
static size_t g_tx_head, g_tx_tail; /* bytes [tail, head) wait for the host */
static unsigned long g_tx_dropped;

static void uart_out_hook(struct avr_irq_t *irq, uint32_t value, void *param)
{
	(void)irq;
	(void)param;
	size_t next = (g_tx_head + 1) % sizeof g_tx_ring;
	if (next == g_tx_tail) { /* the host stopped reading for 16 KiB: drop, and count */
		g_tx_dropped++;
		return;
	}
	g_tx_ring[g_tx_head] = (uint8_t)value;
	g_tx_head = next;
	if ((uint8_t)value == 0) /* a frame delimiter: the firmware finished a reply */
		printf("TXFRAME %.1f\n", t_us(g_avr->cycle));
}

static void uart_xon_hook(struct avr_irq_t *irq, uint32_t value, void *param)
{
	(void)irq, (void)value, (void)param;
	g_uart_xoff = 0;
}

static void uart_xoff_hook(struct avr_irq_t *irq, uint32_t value, void *param)
{
	(void)irq, (void)value, (void)param;
	g_uart_xoff = 1;
}

static const char *bridge_open(void)
{
	g_pty_master = posix_openpt(O_RDWR | O_NOCTTY);
	if (g_pty_master < 0 || grantpt(g_pty_master) || unlockpt(g_pty_master))
		return NULL;
	const char *name = ptsname(g_pty_master);
	if (!name)
		return NULL;
	/* Keep a slave fd open: the master then never reads EIO when a host closes the port (or
	 * is killed) and another opens it; raw mode so no byte is translated or echoed. */
	g_pty_slave = open(name, O_RDWR | O_NOCTTY);
	if (g_pty_slave < 0)
		return NULL;
	struct termios tio;
	if (tcgetattr(g_pty_slave, &tio) == 0) {
		cfmakeraw(&tio);
		tcsetattr(g_pty_slave, TCSANOW, &tio);
	}
	fcntl(g_pty_master, F_SETFL, fcntl(g_pty_master, F_GETFL) | O_NONBLOCK);
	uint32_t flags = 0;
	avr_ioctl(g_avr, AVR_IOCTL_UART_GET_FLAGS('0'), &flags);
	/* No console echo, and no usleep(1) each time the firmware polls UCSR0A with nothing to
	 * read (simavr's POLL_SLEEP): the Arduino core polls it on every Serial.write, and those
	 * sleeps made the simulation run well below real time. */
	flags &= ~(AVR_UART_FLAG_STDIO | AVR_UART_FLAG_POLL_SLEEP);
	avr_ioctl(g_avr, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
	g_uart_in = avr_io_getirq(g_avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT);
	avr_irq_register_notify(avr_io_getirq(g_avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT),
				uart_out_hook, NULL);
	avr_irq_register_notify(avr_io_getirq(g_avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XON),
				uart_xon_hook, NULL);
	avr_irq_register_notify(avr_io_getirq(g_avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XOFF),
				uart_xoff_hook, NULL);
	return name;
}

static void bridge_poll(void)
{
	/* firmware -> host */
	while (g_tx_tail != g_tx_head) {
		size_t end = g_tx_head > g_tx_tail ? g_tx_head : sizeof g_tx_ring;
		ssize_t n = write(g_pty_master, g_tx_ring + g_tx_tail, end - g_tx_tail);
		if (n <= 0)
			break; /* pty full (host not reading) or closed: try again next poll */
		g_tx_tail = (g_tx_tail + (size_t)n) % sizeof g_tx_ring;
	}
	/* host -> firmware, one byte at a time while the UART FIFO has room */
	static double rx_first_us = -1.0; /* when the first byte of the frame went in */
	uint8_t b;
	while (!g_uart_xoff && read(g_pty_master, &b, 1) == 1) {
		if (rx_first_us < 0)
			rx_first_us = t_us(g_avr->cycle);
		avr_raise_irq(g_uart_in, b);
		if (b == 0) {
			printf("RXFRAME %.1f\n", rx_first_us);
			rx_first_us = -1.0;
		}
	}
}

static void on_signal(int sig)
{
	g_signal = sig;
}

static double wall_s(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return ts.tv_sec + ts.tv_nsec * 1e-9;
}

static void print_positions(void)
{
	for (int i = 0; i < 4; i++)
		printf(" %d", g_motor[i].position);
	printf("\n");
}

static int hook_pin(char port, int bit, avr_irq_notify_t fn, void *param)
{
	avr_irq_t *irq = avr_io_getirq(g_avr, AVR_IOCTL_IOPORT_GETIRQ(port), bit);
	if (!irq) {
		fprintf(stderr, "swrig_hil: no IRQ for pin P%c%d on this MCU\n", port, bit);
		return -1;
	}
	avr_irq_register_notify(irq, fn, param);
	return 0;
}

static void usage(const char *argv0)
{
	fprintf(stderr,
		"usage: %s [-m MCU] [-f HZ] [-t LIMIT_S] [-r] [-i IDLE_MS] FIRMWARE.elf|.hex\n",
		argv0);
}

int main(int argc, char **argv)
{
	const char *mmcu = "atmega328p";
	unsigned long freq = 16000000UL;
	double limit_s = 60.0, idle_ms = 20.0;
	int realtime = 0, opt;

	while ((opt = getopt(argc, argv, "m:f:t:ri:h")) != -1) {
		switch (opt) {
		case 'm': mmcu = optarg; break;
		case 'f': freq = strtoul(optarg, NULL, 10); break;
		case 't': limit_s = atof(optarg); break;
		case 'r': realtime = 1; break;
		case 'i': idle_ms = atof(optarg); break;
		default: usage(argv[0]); return 2;
		}
	}
	if (optind != argc - 1 || freq == 0 || limit_s <= 0 || idle_ms <= 0) {
		usage(argv[0]);
		return 2;
	}
	const char *path = argv[optind];

	/* Line-buffered so that a reading process sees each event as it happens. */
	setvbuf(stdout, NULL, _IOLBF, 0);

	elf_firmware_t fw;
	memset(&fw, 0, sizeof fw);
	size_t plen = strlen(path);
	if (plen > 4 && strcmp(path + plen - 4, ".hex") == 0) {
		uint32_t size = 0, start = 0;
		uint8_t *flash = read_ihex_file(path, &size, &start);
		if (!flash) {
			fprintf(stderr, "swrig_hil: cannot read Intel HEX file %s\n", path);
			return 1;
		}
		fw.flash = flash;
		fw.flashsize = size;
		fw.flashbase = start;
	} else if (elf_read_firmware(path, &fw) != 0) {
		fprintf(stderr, "swrig_hil: cannot read ELF firmware %s\n", path);
		return 1;
	}
	if (!fw.mmcu[0])
		snprintf(fw.mmcu, sizeof fw.mmcu, "%s", mmcu);
	if (!fw.frequency)
		fw.frequency = freq;

	g_avr = avr_make_mcu_by_name(fw.mmcu);
	if (!g_avr) {
		fprintf(stderr, "swrig_hil: simavr does not know MCU '%s'\n", fw.mmcu);
		return 1;
	}
	avr_init(g_avr);
	g_avr->log = LOG_WARNING;
	avr_load_firmware(g_avr, &fw);

	for (int i = 0; i < 4; i++) {
		if (hook_pin(PINS[i].step_port, PINS[i].step_bit, step_hook, &g_motor[i]) ||
		    hook_pin(PINS[i].dir_port, PINS[i].dir_bit, dir_hook, &g_motor[i]))
			return 1;
	}
	if (hook_pin(STROBE_PORT, STROBE_BIT, strobe_hook, NULL) ||
	    hook_pin(ENABLE_PORT, ENABLE_BIT, enable_hook, NULL))
		return 1;
	fcntl(STDIN_FILENO, F_SETFL, fcntl(STDIN_FILENO, F_GETFL) | O_NONBLOCK);

	/* SIGINT/SIGTERM end the run loop so that the EXIT line is still printed. */
	struct sigaction sa;
	memset(&sa, 0, sizeof sa);
	sa.sa_handler = on_signal;
	sigaction(SIGINT, &sa, NULL);
	sigaction(SIGTERM, &sa, NULL);
	signal(SIGPIPE, SIG_IGN);

	const char *pty_name = bridge_open();
	if (!pty_name) {
		fprintf(stderr, "swrig_hil: could not create a pseudo-terminal: %s\n", strerror(errno));
		return 1;
	}
	printf("PTY %s\n", pty_name);

	const pid_t parent = getppid();
	const avr_cycle_count_t check_every = g_avr->frequency / 1000; /* 1 ms simulated */
	const avr_cycle_count_t idle_cycles =
		(avr_cycle_count_t)(idle_ms * 1e-3 * g_avr->frequency);
	avr_cycle_count_t next_check = check_every;
	const double t0 = wall_s();
	const char *reason = "limit";
	int state = cpu_Running;

	const avr_cycle_count_t settle = (avr_cycle_count_t)(IOFF_SETTLE_S * g_avr->frequency);
	const avr_cycle_count_t bridge_every = g_avr->frequency / 1000000 * BRIDGE_POLL_US;
	avr_cycle_count_t next_bridge = 0;
	for (;;) {
		state = avr_run(g_avr);
		if (state == cpu_Done || state == cpu_Crashed) {
			reason = state == cpu_Done ? "done" : "crashed";
			break;
		}
		/* One instruction per avr_run: SREG's I bit after it tells whether interrupts could
		 * be taken. A stretch ends at the first instruction boundary with I set. */
		if (g_avr->cycle - g_reset_cycle > settle) {
			if (!g_avr->sreg[S_I]) {
				if (!g_ioff_start) {
					g_ioff_start = g_avr->cycle;
					g_ioff_pc = g_avr->pc;
				}
			} else if (g_ioff_start) {
				avr_cycle_count_t len = g_avr->cycle - g_ioff_start;
				if (len > g_ioff_max) {
					g_ioff_max = len;
					g_ioff_max_end = g_avr->cycle;
					g_ioff_max_pc = g_ioff_pc;
				}
				g_ioff_start = 0;
			}
		}
		if (g_avr->cycle >= next_bridge) {
			next_bridge = g_avr->cycle + bridge_every;
			bridge_poll();
		}
		if (g_avr->cycle < next_check)
			continue;
		next_check = g_avr->cycle + check_every;

		if (g_stepping && g_avr->cycle - g_last_step_cycle > idle_cycles) {
			g_stepping = 0;
			printf("STEPSTOP %.1f", t_us(g_last_step_cycle));
			print_positions();
		}
		poll_stdin();
		if (g_signal) {
			reason = "signal";
			break;
		}
		double elapsed = wall_s() - t0;
		if (elapsed >= limit_s)
			break;
		if (getppid() != parent) {
			reason = "orphaned"; /* the test process died: do not linger */
			break;
		}
		if (realtime) {
			/* Ahead of the wall clock: wait, but wake as soon as the host writes, so a
			 * request never sits in the pty for the rest of the sleep. */
			double ahead = (double)g_avr->cycle / g_avr->frequency - elapsed;
			if (ahead > 0.0005) {
				bridge_poll();
				double wait = ahead < 0.001 ? ahead : 0.001;
				struct timespec ts = {0, (long)(wait * 1e9)};
				struct pollfd pfd = {g_pty_master, POLLIN, 0};
				ppoll(&pfd, 1, &ts, NULL);
			}
		}
	}

	print_ioff();
	printf("EXIT %s %.1f", reason, t_us(g_avr->cycle));
	print_positions();
	fflush(stdout);
	bridge_poll();
	if (g_tx_dropped)
		fprintf(stderr, "swrig_hil: dropped %lu firmware bytes the host never read\n",
			g_tx_dropped);
	return state == cpu_Crashed ? 3 : 0;
}
