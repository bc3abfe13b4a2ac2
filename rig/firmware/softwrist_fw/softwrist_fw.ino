// softwrist rig firmware: 4 step/dir stepper drivers on an Arduino Uno (ATmega328P, 16 MHz)
// speaking the softwrist binary protocol v2 (rig/PROTOCOL.md) on UART0 at SWRIG_BAUD (default
// 1 Mbaud: UBRR 1 with U2X at 16 MHz is exact; build with BAUD=115200 for the slow link).
//
// Built with the Arduino core (HardwareSerial, millis) by rig/firmware/Makefile; it also opens
// in the Arduino IDE unchanged (all functions are defined before use, no generated prototypes
// needed).
//
// Pinout (matches the common "CNC shield V3" for Uno; A axis jumpered to D12/D13):
//
//   motor  axis  STEP         DIR
//   0      X     D2  (PD2)    D5  (PD5)
//   1      Y     D3  (PD3)    D6  (PD6)
//   2      Z     D4  (PD4)    D7  (PD7)
//   3      A     D12 (PB4)    D13 (PB5)
//   driver enable (all, active low): D8 (PB0)
//   frame strobe: D9 (PB1) toggles on every valid frame received (scope / emulator probe)
//   UART0: D0 RX, D1 TX
//
// Timing: Timer1 interrupts at 10 kHz. Each tick ends the previous step pulses, runs the host
// watchdog, updates at most one motor's velocity (each motor once per millisecond), and
// raises step pulses from per-motor phase accumulators. The tick re-enables interrupts after
// its pin writes (ISR_NOBLOCK), so the UART's RX interrupt (the Arduino core's ring buffer)
// is never held off for the tick's few hundred cycles: at 1 Mbaud a byte lasts 160 cycles.
//
// Safety (rig/PROTOCOL.md, "Watchdog" and "Zero and limits"):
// - a watchdog trip (no valid frame for WATCHDOG_MS while the drivers are on) halts every
//   motor and latches; the drivers are released HOLD_MS later. Only REARM clears the latch;
//   SET_TARGETS is answered with the latched status and not applied.
// - STOP halts and releases the drivers HOLD_MS later (the end of every run).
// - motion needs HELLO, SET_LIMITS (per-motor position window inside +-ABS_LIMIT) and ZERO
//   (the host's confirmation that every tendon is just slack; positions count from there).

#include <Arduino.h>
#include <avr/pgmspace.h>
#include <util/atomic.h>

// ---- protocol constants (must match softwrist_rig/protocol.py) ----------------------------
#define PROTOCOL_VERSION 2
#define FW_MAJOR 0
#define FW_MINOR 2
#define FW_PATCH 0
static const uint8_t BOARD_ID[4] = {'U', 'N', 'O', '3'};

enum {
  CMD_HELLO = 0x01,
  CMD_SET_TARGETS = 0x02,
  CMD_STOP = 0x03,
  CMD_STATUS = 0x04,
  CMD_HEARTBEAT = 0x05,
  CMD_REARM = 0x06,
  CMD_SET_LIMITS = 0x07,
  CMD_ZERO = 0x08,
  CMD_HELLO_REPLY = 0x81,
  CMD_STATUS_REPLY = 0x84,
  CMD_ACK = 0x90,
  CMD_NAK = 0x91,
};

enum {
  FLAG_MOVING = 0x01,
  FLAG_WATCHDOG = 0x02,
  FLAG_STOPPED = 0x04,
  FLAG_FAULT = 0x08,
  FLAG_READY = 0x10,
  FLAG_ZEROED = 0x20,
  FLAG_DRIVERS = 0x40,
  FLAG_LIMITS = 0x80,
};

enum { FAULT_NONE = 0, FAULT_SOFT_LIMIT = 1, FAULT_WATCHDOG = 2, FAULT_POSITION_LIMIT = 3 };

enum {
  NAK_BAD_VERSION = 1,
  NAK_UNKNOWN_COMMAND = 2,
  NAK_BAD_LENGTH = 3,
  NAK_SOFT_LIMIT = 4,
  NAK_NOT_READY = 5,
  NAK_NOT_ZEROED = 6,
  NAK_BUSY = 7,
};

#define HEADER_SIZE 4
#define CRC_SIZE 4
#define MAX_PAYLOAD 32
#define MAX_RAW (HEADER_SIZE + MAX_PAYLOAD + CRC_SIZE)
#define MAX_ENCODED (MAX_RAW + 1)

// ---- motion limits ------------------------------------------------------------------------
#define N_MOTORS 4
#define TICK_HZ 10000
// A pulse is high for one tick and needs a low tick after it, so at most TICK_HZ/2; 3000
// leaves margin and is ~1 rev/s at 1/16 microstepping (3200 steps/rev).
#define MAX_STEPS_PER_S 3000
#define ACCEL_STEPS_PER_S2 20000L
#define VEL_UPDATE_HZ 1000
#define DV (ACCEL_STEPS_PER_S2 / VEL_UPDATE_HZ)  // velocity change per update, steps/s
// ABS_LIMIT: the most any window of SET_LIMITS may span from zero, 2 spool turns at 1/16
// microstepping (6400 steps = 75 mm of tendon on a 6 mm spool): beyond it a tendon of the wrist
// would be wound past its travel whatever the host asks. Targets outside the host's window are
// refused; a motor found OVERSHOOT steps beyond it (it may overshoot a target by a few steps
// while braking) is halted with FAULT_POSITION_LIMIT.
#define ABS_LIMIT 6400L
#define OVERSHOOT 64
// Below this speed a motor that reaches its target stops dead instead of overshooting.
#define V_SNAP 300
#define WATCHDOG_MS 100
#define WATCHDOG_TICKS ((uint16_t)((uint32_t)WATCHDOG_MS * TICK_HZ / 1000))
// After a trip or a STOP the motors hold their position this long (the wrist does not spring
// back while the host may still re-arm), then the drivers are released.
#define HOLD_MS 500
#define HOLD_TICKS ((uint16_t)((uint32_t)HOLD_MS * TICK_HZ / 1000))
#ifndef SWRIG_BAUD
#define SWRIG_BAUD 1000000UL
#endif

// ---- pins ---------------------------------------------------------------------------------
#define STEP_MASK_D ((1 << PD2) | (1 << PD3) | (1 << PD4))
#define DIR_MASK_D ((1 << PD5) | (1 << PD6) | (1 << PD7))
#define STEP_MASK_B (1 << PB4)
#define DIR_MASK_B (1 << PB5)
#define ENABLE_BIT (1 << PB0)
#define STROBE_BIT (1 << PB1)

static const uint8_t STEP_BIT_D[N_MOTORS] = {1 << PD2, 1 << PD3, 1 << PD4, 0};
static const uint8_t DIR_BIT_D[N_MOTORS] = {1 << PD5, 1 << PD6, 1 << PD7, 0};

// ---- state shared between the ISR and the main loop (guarded by ATOMIC_BLOCK) -------------
static volatile int32_t g_pos[N_MOTORS];
static volatile int32_t g_target[N_MOTORS];
static volatile int16_t g_vel[N_MOTORS];  // signed steps/s
static uint16_t g_phase[N_MOTORS];        // ISR only: step phase accumulator, units 1/TICK_HZ
static volatile uint16_t g_silent_ticks;  // ticks since the last valid frame
static volatile uint8_t g_latched;        // FLAG_WATCHDOG | FLAG_STOPPED
static volatile uint8_t g_fault = FAULT_NONE;
static volatile uint8_t g_fault_motor = 0xFF;
static volatile bool g_drivers = false;      // drivers enabled (ENABLE low)
static volatile uint16_t g_release_ticks;    // > 0: release the drivers when it reaches 0
static int32_t g_lo[N_MOTORS], g_hi[N_MOTORS];  // position window from SET_LIMITS

// ---- main-loop state ----------------------------------------------------------------------
static bool g_ready = false;
static bool g_limits = false;
static bool g_zeroed = false;
static uint16_t g_bad_frames = 0;
static uint8_t g_rx[MAX_ENCODED];
static uint8_t g_rx_len = 0;
static bool g_rx_overflow = false;

// Halt a motor where it stands. Caller must have interrupts disabled (ISR or ATOMIC).
static inline void halt_one_unlocked(uint8_t i) {
  g_target[i] = g_pos[i];
  g_vel[i] = 0;
  g_phase[i] = 0;
}

static void halt_all_unlocked(void) {
  for (uint8_t i = 0; i < N_MOTORS; i++) halt_one_unlocked(i);
}

static inline void set_dir(uint8_t i, bool forward) {
  if (i < 3) {
    if (forward) PORTD |= DIR_BIT_D[i]; else PORTD &= ~DIR_BIT_D[i];
  } else {
    if (forward) PORTB |= DIR_MASK_B; else PORTB &= ~DIR_MASK_B;
  }
}

// Velocity update for one motor: accelerate toward the target at ACCEL, brake when the
// stopping distance v^2 / (2a) reaches the remaining distance, never exceed MAX_STEPS_PER_S.
static void update_velocity(uint8_t i) {
  int32_t d = g_target[i] - g_pos[i];
  int16_t v = g_vel[i];
  if (d == 0 && v >= -DV && v <= DV) {
    g_vel[i] = 0;
    g_phase[i] = 0;
    return;
  }
  bool brake;
  if (v == 0) {
    brake = false;
  } else if ((v > 0) != (d > 0) || d == 0) {
    brake = true;  // moving away from (or sitting on) the target: slow down first
  } else {
    uint32_t ad = d > 0 ? (uint32_t)d : (uint32_t)(-d);
    // Beyond 1000 steps no speed up to MAX needs braking (v^2/2a <= 225); clamping keeps
    // 2*a*ad inside 32 bits.
    if (ad > 1000) ad = 1000;
    uint32_t vv = (uint32_t)((int32_t)v * v);
    brake = vv >= 2UL * ACCEL_STEPS_PER_S2 * ad;
  }
  if (brake) {
    if (v > 0) v = v > DV ? v - DV : 0;
    else v = v < -DV ? v + DV : 0;
  } else {
    v += d > 0 ? DV : -DV;
    if (v > MAX_STEPS_PER_S) v = MAX_STEPS_PER_S;
    if (v < -MAX_STEPS_PER_S) v = -MAX_STEPS_PER_S;
  }
  if (v == 0) g_phase[i] = 0;  // so the first step after a reversal is >= 1 update away
  else set_dir(i, v > 0);      // direction set >= 100 us before any step in it
  g_vel[i] = v;
}

static inline void drivers_on(void) {
  PORTB &= ~ENABLE_BIT;  // active low
  g_drivers = true;
  g_release_ticks = 0;
}

static inline void drivers_off(void) {
  PORTB |= ENABLE_BIT;
  g_drivers = false;
  g_release_ticks = 0;
}

// Halt now, release the drivers HOLD_MS later. Interrupts disabled by the caller.
static void halt_and_release_unlocked(uint8_t why) {
  halt_all_unlocked();
  g_latched |= why;
  if (g_drivers && g_release_ticks == 0) g_release_ticks = HOLD_TICKS;
}

// The step tick. ISR_NOBLOCK: the compiler's prologue sets I again first thing, so the UART
// RX interrupt can preempt the tick (the tick cannot preempt itself: it lasts < 1000 cycles
// of its 1600-cycle period). Only the main loop shares this state, and it cannot run while
// the tick does; its ATOMIC_BLOCKs keep its own reads consistent.
ISR(TIMER1_COMPA_vect, ISR_NOBLOCK) {
  static uint8_t update_slot = 0;
  // End the pulses raised in the previous tick (pulse width = 100 us).
  PORTD &= ~STEP_MASK_D;
  PORTB &= ~STEP_MASK_B;

  // Host watchdog: halt as soon as WATCHDOG_TICKS passed without a valid frame while the
  // drivers are on (holding tension counts: a dead host must not leave them energised).
  if (g_silent_ticks < 0xFFFF) g_silent_ticks++;
  if (g_silent_ticks >= WATCHDOG_TICKS && g_drivers && g_release_ticks == 0) {
    halt_and_release_unlocked(FLAG_WATCHDOG);
    g_fault = FAULT_WATCHDOG;
    g_fault_motor = 0xFF;
  }
  if (g_release_ticks && --g_release_ticks == 0) drivers_off();

  // One motor's velocity per tick keeps the ISR short; 10 slots per ms give each motor one
  // update per millisecond (slots 4..9 are idle).
  if (update_slot < N_MOTORS) update_velocity(update_slot);
  if (++update_slot >= TICK_HZ / VEL_UPDATE_HZ) update_slot = 0;

  uint8_t step_d = 0, step_b = 0;
  for (uint8_t i = 0; i < N_MOTORS; i++) {
    int16_t v = g_vel[i];
    if (v == 0) continue;
    g_phase[i] += (uint16_t)(v > 0 ? v : -v);
    if (g_phase[i] < TICK_HZ) continue;
    g_phase[i] -= TICK_HZ;
    if (g_pos[i] == g_target[i] && v >= -V_SNAP && v <= V_SNAP) {
      g_vel[i] = 0;  // arrived slowly enough to stop dead: no overshoot
      g_phase[i] = 0;
      continue;
    }
    g_pos[i] += v > 0 ? 1 : -1;
    if (i < 3) step_d |= STEP_BIT_D[i]; else step_b |= STEP_MASK_B;
    int32_t p = g_pos[i];
    if (p > g_hi[i] + OVERSHOOT || p < g_lo[i] - OVERSHOOT) {
      halt_and_release_unlocked(FLAG_STOPPED);
      g_fault = FAULT_POSITION_LIMIT;
      g_fault_motor = i;
    }
  }
  PORTD |= step_d;
  PORTB |= step_b;
}

// ---- UART0: our own interrupt-driven ring buffers --------------------------------------------
// The Arduino core's HardwareSerial costs ~300 cycles per byte written (a virtual call per byte
// through Print, and an ATOMIC section each), so a 31-byte reply took 0.63 ms to hand over at
// 1 Mbaud. Here the RX interrupt only stores the byte (a 256-byte ring: an index that wraps by
// itself) and the TX interrupt only sends the next one; send_frame copies a whole frame into
// the TX ring at once. Neither interrupt holds the CPU for more than a few dozen cycles.
static volatile uint8_t g_rxq[256];
static volatile uint8_t g_rxq_head, g_rxq_tail;  // bytes [tail, head) wait for the main loop
static volatile uint8_t g_txq[128];
static volatile uint8_t g_txq_head, g_txq_tail;  // indices mod 128
static volatile uint16_t g_rx_overruns;          // bytes lost: ring full or UART data overrun

ISR(USART_RX_vect) {
  uint8_t status = UCSR0A;
  uint8_t b = UDR0;
  uint8_t next = g_rxq_head + 1;
  if ((status & (1 << DOR0)) || next == g_rxq_tail) {
    if (g_rx_overruns < 0xFFFF) g_rx_overruns++;
    if (next == g_rxq_tail) return;
  }
  g_rxq[g_rxq_head] = b;
  g_rxq_head = next;
}

ISR(USART_UDRE_vect) {
  uint8_t t = g_txq_tail;
  if (t == g_txq_head) {
    UCSR0B &= ~(1 << UDRIE0);  // nothing left: stop asking
    return;
  }
  UDR0 = g_txq[t];
  g_txq_tail = (t + 1) & 127;
}

static void uart_begin(uint32_t baud) {
  // U2X: 16 MHz / (8 (UBRR + 1)); 1 Mbaud -> UBRR 1 (exact), 115200 -> UBRR 16 (+2.1 %, as
  // the Arduino core and the Uno's bootloader use).
  UCSR0A = 1 << U2X0;
  uint16_t ubrr = (uint16_t)((F_CPU / 4 / baud - 1) / 2);
  UBRR0H = ubrr >> 8;
  UBRR0L = ubrr;
  UCSR0C = (1 << UCSZ01) | (1 << UCSZ00);  // 8N1
  UCSR0B = (1 << RXEN0) | (1 << TXEN0) | (1 << RXCIE0);
}

// Queue n bytes for sending; waits (interrupts on) only if the ring is full, which a reply of
// at most 42 bytes after the previous one never finds at the protocol's one request at a time.
static void uart_write(const uint8_t *p, uint8_t n) {
  while (n--) {
    uint8_t next = (g_txq_head + 1) & 127;
    while (next == g_txq_tail) {
    }
    g_txq[g_txq_head] = *p++;
    g_txq_head = next;
  }
  UCSR0B |= 1 << UDRIE0;  // a single sbi-like read-modify-write; the ISR only clears it
}

// ---- CRC-32/ISO-HDLC (same as zlib.crc32), one table lookup per byte ------------------------
// crc_table[b] is the CRC register after shifting byte b through the reflected polynomial
// 0xEDB88320 eight times (rig/tests/test_firmware.py recomputes it and compares with this
// file). 1 KiB of flash; reading an entry costs ~6 cycles.
static const uint32_t crc_table[256] PROGMEM = {
  0x00000000UL, 0x77073096UL, 0xEE0E612CUL, 0x990951BAUL, 0x076DC419UL, 0x706AF48FUL,
  0xE963A535UL, 0x9E6495A3UL, 0x0EDB8832UL, 0x79DCB8A4UL, 0xE0D5E91EUL, 0x97D2D988UL,
  0x09B64C2BUL, 0x7EB17CBDUL, 0xE7B82D07UL, 0x90BF1D91UL, 0x1DB71064UL, 0x6AB020F2UL,
  0xF3B97148UL, 0x84BE41DEUL, 0x1ADAD47DUL, 0x6DDDE4EBUL, 0xF4D4B551UL, 0x83D385C7UL,
  0x136C9856UL, 0x646BA8C0UL, 0xFD62F97AUL, 0x8A65C9ECUL, 0x14015C4FUL, 0x63066CD9UL,
  0xFA0F3D63UL, 0x8D080DF5UL, 0x3B6E20C8UL, 0x4C69105EUL, 0xD56041E4UL, 0xA2677172UL,
  0x3C03E4D1UL, 0x4B04D447UL, 0xD20D85FDUL, 0xA50AB56BUL, 0x35B5A8FAUL, 0x42B2986CUL,
  0xDBBBC9D6UL, 0xACBCF940UL, 0x32D86CE3UL, 0x45DF5C75UL, 0xDCD60DCFUL, 0xABD13D59UL,
  0x26D930ACUL, 0x51DE003AUL, 0xC8D75180UL, 0xBFD06116UL, 0x21B4F4B5UL, 0x56B3C423UL,
  0xCFBA9599UL, 0xB8BDA50FUL, 0x2802B89EUL, 0x5F058808UL, 0xC60CD9B2UL, 0xB10BE924UL,
  0x2F6F7C87UL, 0x58684C11UL, 0xC1611DABUL, 0xB6662D3DUL, 0x76DC4190UL, 0x01DB7106UL,
  0x98D220BCUL, 0xEFD5102AUL, 0x71B18589UL, 0x06B6B51FUL, 0x9FBFE4A5UL, 0xE8B8D433UL,
  0x7807C9A2UL, 0x0F00F934UL, 0x9609A88EUL, 0xE10E9818UL, 0x7F6A0DBBUL, 0x086D3D2DUL,
  0x91646C97UL, 0xE6635C01UL, 0x6B6B51F4UL, 0x1C6C6162UL, 0x856530D8UL, 0xF262004EUL,
  0x6C0695EDUL, 0x1B01A57BUL, 0x8208F4C1UL, 0xF50FC457UL, 0x65B0D9C6UL, 0x12B7E950UL,
  0x8BBEB8EAUL, 0xFCB9887CUL, 0x62DD1DDFUL, 0x15DA2D49UL, 0x8CD37CF3UL, 0xFBD44C65UL,
  0x4DB26158UL, 0x3AB551CEUL, 0xA3BC0074UL, 0xD4BB30E2UL, 0x4ADFA541UL, 0x3DD895D7UL,
  0xA4D1C46DUL, 0xD3D6F4FBUL, 0x4369E96AUL, 0x346ED9FCUL, 0xAD678846UL, 0xDA60B8D0UL,
  0x44042D73UL, 0x33031DE5UL, 0xAA0A4C5FUL, 0xDD0D7CC9UL, 0x5005713CUL, 0x270241AAUL,
  0xBE0B1010UL, 0xC90C2086UL, 0x5768B525UL, 0x206F85B3UL, 0xB966D409UL, 0xCE61E49FUL,
  0x5EDEF90EUL, 0x29D9C998UL, 0xB0D09822UL, 0xC7D7A8B4UL, 0x59B33D17UL, 0x2EB40D81UL,
  0xB7BD5C3BUL, 0xC0BA6CADUL, 0xEDB88320UL, 0x9ABFB3B6UL, 0x03B6E20CUL, 0x74B1D29AUL,
  0xEAD54739UL, 0x9DD277AFUL, 0x04DB2615UL, 0x73DC1683UL, 0xE3630B12UL, 0x94643B84UL,
  0x0D6D6A3EUL, 0x7A6A5AA8UL, 0xE40ECF0BUL, 0x9309FF9DUL, 0x0A00AE27UL, 0x7D079EB1UL,
  0xF00F9344UL, 0x8708A3D2UL, 0x1E01F268UL, 0x6906C2FEUL, 0xF762575DUL, 0x806567CBUL,
  0x196C3671UL, 0x6E6B06E7UL, 0xFED41B76UL, 0x89D32BE0UL, 0x10DA7A5AUL, 0x67DD4ACCUL,
  0xF9B9DF6FUL, 0x8EBEEFF9UL, 0x17B7BE43UL, 0x60B08ED5UL, 0xD6D6A3E8UL, 0xA1D1937EUL,
  0x38D8C2C4UL, 0x4FDFF252UL, 0xD1BB67F1UL, 0xA6BC5767UL, 0x3FB506DDUL, 0x48B2364BUL,
  0xD80D2BDAUL, 0xAF0A1B4CUL, 0x36034AF6UL, 0x41047A60UL, 0xDF60EFC3UL, 0xA867DF55UL,
  0x316E8EEFUL, 0x4669BE79UL, 0xCB61B38CUL, 0xBC66831AUL, 0x256FD2A0UL, 0x5268E236UL,
  0xCC0C7795UL, 0xBB0B4703UL, 0x220216B9UL, 0x5505262FUL, 0xC5BA3BBEUL, 0xB2BD0B28UL,
  0x2BB45A92UL, 0x5CB36A04UL, 0xC2D7FFA7UL, 0xB5D0CF31UL, 0x2CD99E8BUL, 0x5BDEAE1DUL,
  0x9B64C2B0UL, 0xEC63F226UL, 0x756AA39CUL, 0x026D930AUL, 0x9C0906A9UL, 0xEB0E363FUL,
  0x72076785UL, 0x05005713UL, 0x95BF4A82UL, 0xE2B87A14UL, 0x7BB12BAEUL, 0x0CB61B38UL,
  0x92D28E9BUL, 0xE5D5BE0DUL, 0x7CDCEFB7UL, 0x0BDBDF21UL, 0x86D3D2D4UL, 0xF1D4E242UL,
  0x68DDB3F8UL, 0x1FDA836EUL, 0x81BE16CDUL, 0xF6B9265BUL, 0x6FB077E1UL, 0x18B74777UL,
  0x88085AE6UL, 0xFF0F6A70UL, 0x66063BCAUL, 0x11010B5CUL, 0x8F659EFFUL, 0xF862AE69UL,
  0x616BFFD3UL, 0x166CCF45UL, 0xA00AE278UL, 0xD70DD2EEUL, 0x4E048354UL, 0x3903B3C2UL,
  0xA7672661UL, 0xD06016F7UL, 0x4969474DUL, 0x3E6E77DBUL, 0xAED16A4AUL, 0xD9D65ADCUL,
  0x40DF0B66UL, 0x37D83BF0UL, 0xA9BCAE53UL, 0xDEBB9EC5UL, 0x47B2CF7FUL, 0x30B5FFE9UL,
  0xBDBDF21CUL, 0xCABAC28AUL, 0x53B39330UL, 0x24B4A3A6UL, 0xBAD03605UL, 0xCDD70693UL,
  0x54DE5729UL, 0x23D967BFUL, 0xB3667A2EUL, 0xC4614AB8UL, 0x5D681B02UL, 0x2A6F2B94UL,
  0xB40BBE37UL, 0xC30C8EA1UL, 0x5A05DF1BUL, 0x2D02EF8DUL
};

static uint32_t crc32(const uint8_t *data, uint8_t n) {
  uint32_t crc = 0xFFFFFFFFUL;
  while (n--) crc = (crc >> 8) ^ pgm_read_dword(&crc_table[(uint8_t)(crc ^ *data++)]);
  return ~crc;
}

// ---- COBS ---------------------------------------------------------------------------------
// Decode in place; returns decoded length or -1 if malformed. Output never outruns input.
static int16_t cobs_decode(uint8_t *buf, uint8_t n) {
  uint8_t in = 0, out = 0;
  while (in < n) {
    uint8_t code = buf[in++];
    if (code == 0 || (uint16_t)in + code - 1 > n) return -1;
    for (uint8_t k = 1; k < code; k++) buf[out++] = buf[in++];
    if (code != 0xFF && in < n) buf[out++] = 0;
  }
  return out;
}

static uint8_t cobs_encode(const uint8_t *src, uint8_t n, uint8_t *dst) {
  uint8_t code_at = 0, out = 1, code = 1;
  for (uint8_t i = 0; i < n; i++) {
    if (src[i] == 0) {
      dst[code_at] = code;
      code_at = out++;
      code = 1;
    } else {
      dst[out++] = src[i];
      if (++code == 0xFF) {
        dst[code_at] = code;
        code_at = out++;
        code = 1;
      }
    }
  }
  dst[code_at] = code;
  return out;
}

// ---- replies ------------------------------------------------------------------------------
static void put_u16(uint8_t *p, uint16_t v) { p[0] = v; p[1] = v >> 8; }
static void put_u32(uint8_t *p, uint32_t v) {
  p[0] = v; p[1] = v >> 8; p[2] = v >> 16; p[3] = v >> 24;
}
static int32_t get_i32(const uint8_t *p) {
  return (int32_t)((uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) |
                   ((uint32_t)p[3] << 24));
}

static void send_frame(uint8_t seq, uint8_t cmd, const uint8_t *payload, uint8_t len) {
  uint8_t raw[MAX_RAW];
  uint8_t enc[MAX_ENCODED + 1];
  raw[0] = PROTOCOL_VERSION;
  raw[1] = seq;
  raw[2] = cmd;
  raw[3] = len;
  for (uint8_t i = 0; i < len; i++) raw[HEADER_SIZE + i] = payload[i];
  put_u32(raw + HEADER_SIZE + len, crc32(raw, HEADER_SIZE + len));
  uint8_t n = cobs_encode(raw, HEADER_SIZE + len + CRC_SIZE, enc);
  enc[n++] = 0;
  uart_write(enc, n);
}

static void send_ack(uint8_t seq, uint8_t cmd) { send_frame(seq, CMD_ACK, &cmd, 1); }

static void send_nak(uint8_t seq, uint8_t cmd, uint8_t code, uint8_t detail) {
  uint8_t p[3] = {cmd, code, detail};
  send_frame(seq, CMD_NAK, p, 3);
}

// Only REARM clears a latched trip, a STOP or a fault (HELLO does not: a host that reconnects
// must see what happened and re-arm on purpose).
static void clear_latches(void) {
  ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
    g_latched = 0;
    g_fault = FAULT_NONE;
    g_fault_motor = 0xFF;
  }
}

static void send_hello_reply(uint8_t seq) {
  uint8_t p[14];
  p[0] = PROTOCOL_VERSION;
  p[1] = FW_MAJOR;
  p[2] = FW_MINOR;
  p[3] = FW_PATCH;
  for (uint8_t i = 0; i < 4; i++) p[4 + i] = BOARD_ID[i];
  put_u16(p + 8, MAX_STEPS_PER_S);
  put_u32(p + 10, ABS_LIMIT);
  send_frame(seq, CMD_HELLO_REPLY, p, sizeof p);
}

static void send_status(uint8_t seq) {
  uint8_t p[25];
  int32_t pos[N_MOTORS];
  uint8_t flags, fault, motor;
  for (uint8_t i = 0; i < N_MOTORS; i++) ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { pos[i] = g_pos[i]; }
  ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
    flags = g_latched | (g_drivers ? FLAG_DRIVERS : 0);
    fault = g_fault;
    motor = g_fault_motor;
  }
  // motion_pending reads 4 x 6 bytes: outside the cli above, one motor at a time.
  for (uint8_t i = 0; i < N_MOTORS; i++) {
    bool moving;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { moving = g_vel[i] != 0 || g_pos[i] != g_target[i]; }
    if (moving) flags |= FLAG_MOVING;
  }
  if (fault != FAULT_NONE) flags |= FLAG_FAULT;
  if (g_ready) flags |= FLAG_READY;
  if (g_zeroed) flags |= FLAG_ZEROED;
  if (g_limits) flags |= FLAG_LIMITS;
  for (uint8_t i = 0; i < N_MOTORS; i++) put_u32(p + 4 * i, (uint32_t)pos[i]);
  p[16] = flags;
  p[17] = fault;
  p[18] = motor;
  put_u16(p + 19, g_bad_frames);
  put_u32(p + 21, millis());
  send_frame(seq, CMD_STATUS_REPLY, p, sizeof p);
}

// Exact payload length of every request (fixed-size frames); 0xFF: not a request.
static uint8_t expected_length(uint8_t cmd) {
  switch (cmd) {
    case CMD_HELLO: return 1;
    case CMD_SET_TARGETS: return 4 * N_MOTORS;
    case CMD_SET_LIMITS: return 8 * N_MOTORS;
    case CMD_STOP: case CMD_STATUS: case CMD_HEARTBEAT: case CMD_REARM: case CMD_ZERO: return 0;
    default: return 0xFF;
  }
}

static void count_bad(void) {
  if (g_bad_frames < 0xFFFF) g_bad_frames++;
}

static bool any_motion(void) {
  for (uint8_t i = 0; i < N_MOTORS; i++) {
    bool m;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { m = g_vel[i] != 0 || g_pos[i] != g_target[i]; }
    if (m) return true;
  }
  return false;
}

static void handle_set_targets(uint8_t seq, const uint8_t *payload) {
  if (!g_ready || !g_limits) { send_nak(seq, CMD_SET_TARGETS, NAK_NOT_READY, 0); return; }
  if (!g_zeroed) { send_nak(seq, CMD_SET_TARGETS, NAK_NOT_ZEROED, 0); return; }
  uint8_t latched;
  ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { latched = g_latched & FLAG_WATCHDOG; }
  if (latched || g_fault == FAULT_POSITION_LIMIT) {
    send_status(seq);  // not applied: the host reads the latch in this reply and ends its run
    return;
  }
  int32_t t[N_MOTORS];
  for (uint8_t i = 0; i < N_MOTORS; i++) {
    t[i] = get_i32(payload + 4 * i);
    if (t[i] > g_hi[i] || t[i] < g_lo[i]) {
      // All or nothing: the other motors keep their previous targets too.
      ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
        g_fault = FAULT_SOFT_LIMIT;
        g_fault_motor = i;
      }
      send_nak(seq, CMD_SET_TARGETS, NAK_SOFT_LIMIT, i);
      return;
    }
  }
  // One motor per critical section: each is a few dozen cycles, so the UART's RX interrupt is
  // never held off for a byte time (rig/PROTOCOL.md, "Timing"); the motors are independent.
  for (uint8_t i = 0; i < N_MOTORS; i++) ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { g_target[i] = t[i]; }
  ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
    g_latched &= ~FLAG_STOPPED;  // a new move after a STOP is a new run segment
    if (g_fault == FAULT_SOFT_LIMIT) { g_fault = FAULT_NONE; g_fault_motor = 0xFF; }
    drivers_on();
  }
  send_status(seq);  // one round trip per tick: the reply is the status
}

static void handle_set_limits(uint8_t seq, const uint8_t *payload) {
  if (any_motion()) { send_nak(seq, CMD_SET_LIMITS, NAK_BUSY, 0); return; }
  int32_t lo[N_MOTORS], hi[N_MOTORS];
  for (uint8_t i = 0; i < N_MOTORS; i++) {
    lo[i] = get_i32(payload + 8 * i);
    hi[i] = get_i32(payload + 8 * i + 4);
    if (lo[i] > 0 || hi[i] < 0 || lo[i] < -ABS_LIMIT || hi[i] > ABS_LIMIT) {
      send_nak(seq, CMD_SET_LIMITS, NAK_SOFT_LIMIT, i);
      return;
    }
  }
  for (uint8_t i = 0; i < N_MOTORS; i++) {
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { g_lo[i] = lo[i]; g_hi[i] = hi[i]; }
  }
  g_limits = true;
  send_ack(seq, CMD_SET_LIMITS);
}

// A complete chunk between delimiters: validate, then act.
static void handle_chunk(uint8_t *buf, uint8_t n) {
  int16_t len = cobs_decode(buf, n);
  if (len < HEADER_SIZE + CRC_SIZE) { count_bad(); return; }
  uint8_t body = len - CRC_SIZE;
  uint32_t crc = (uint32_t)get_i32(buf + body);
  if (crc32(buf, body) != crc) { count_bad(); return; }  // seq untrustworthy: no reply
  uint8_t version = buf[0], seq = buf[1], cmd = buf[2], plen = buf[3];
  const uint8_t *payload = buf + HEADER_SIZE;
  if (version != PROTOCOL_VERSION) {
    // Reply in our own version so the host can report both numbers (a v1 host stops there).
    count_bad();
    send_nak(seq, cmd, NAK_BAD_VERSION, PROTOCOL_VERSION);
    return;
  }
  uint8_t want = expected_length(cmd);
  if (want == 0xFF) { count_bad(); send_nak(seq, cmd, NAK_UNKNOWN_COMMAND, 0); return; }
  if (plen != body - HEADER_SIZE || plen != want) {
    count_bad();
    send_nak(seq, cmd, NAK_BAD_LENGTH, want);
    return;
  }

  // A valid frame: feed the watchdog and toggle the strobe for the bench / emulator.
  ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { g_silent_ticks = 0; }
  PINB = STROBE_BIT;  // writing 1 to PINx toggles the output

  switch (cmd) {
    case CMD_HELLO:
      if (payload[0] != PROTOCOL_VERSION) {
        send_nak(seq, cmd, NAK_BAD_VERSION, PROTOCOL_VERSION);
        return;
      }
      g_ready = true;
      send_hello_reply(seq);
      return;
    case CMD_SET_TARGETS:
      handle_set_targets(seq, payload);
      return;
    case CMD_SET_LIMITS:
      handle_set_limits(seq, payload);
      return;
    case CMD_ZERO:
      if (!g_ready) { send_nak(seq, cmd, NAK_NOT_READY, 0); return; }
      if (any_motion()) { send_nak(seq, cmd, NAK_BUSY, 0); return; }
      for (uint8_t i = 0; i < N_MOTORS; i++) {
        ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { g_pos[i] = 0; g_target[i] = 0; }
      }
      g_zeroed = true;
      send_ack(seq, cmd);
      return;
    case CMD_REARM:
      clear_latches();
      send_ack(seq, cmd);
      return;
    case CMD_STOP:
      for (uint8_t i = 0; i < N_MOTORS; i++) {
        ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { halt_one_unlocked(i); }
      }
      ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { halt_and_release_unlocked(FLAG_STOPPED); }
      send_ack(seq, cmd);
      return;
    case CMD_STATUS:
      send_status(seq);
      return;
    case CMD_HEARTBEAT:
      return;  // no reply: its only job is to feed the watchdog
  }
}

static void rx_byte(uint8_t b) {
  if (b == 0) {
    if (g_rx_overflow) count_bad();
    else if (g_rx_len > 0) handle_chunk(g_rx, g_rx_len);
    g_rx_len = 0;
    g_rx_overflow = false;
    return;
  }
  if (g_rx_len < sizeof g_rx) g_rx[g_rx_len++] = b;
  else g_rx_overflow = true;  // longer than any frame: drop until the next delimiter
}

void setup() {
  // Outputs low, drivers disabled (ENABLE high) until the host commands a move.
  PORTD &= ~(STEP_MASK_D | DIR_MASK_D);
  DDRD |= STEP_MASK_D | DIR_MASK_D;
  PORTB = (PORTB & ~(STEP_MASK_B | DIR_MASK_B | STROBE_BIT)) | ENABLE_BIT;
  DDRB |= STEP_MASK_B | DIR_MASK_B | ENABLE_BIT | STROBE_BIT;

  uart_begin(SWRIG_BAUD);

  // Timer1: CTC mode, prescaler 8 -> 2 MHz, compare at 200 counts -> 10 kHz.
  ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
    TCCR1A = 0;
    TCCR1B = (1 << WGM12) | (1 << CS11);
    TCNT1 = 0;
    OCR1A = (F_CPU / 8 / TICK_HZ) - 1;
    TIMSK1 = (1 << OCIE1A);
  }
}

void loop() {
  while (g_rxq_tail != g_rxq_head) {
    uint8_t b = g_rxq[g_rxq_tail];
    g_rxq_tail = g_rxq_tail + 1;
    rx_byte(b);
  }
}
