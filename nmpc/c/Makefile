# Builds the generated planner pfx with a C compiler and libm only.
CC ?= cc
CFLAGS ?= -O2
CFLAGS += -std=c99 -fPIC

all: libpfx.so libpfx.a example

pfx_casadi.o: pfx_casadi.c pfx_casadi.h
	$(CC) $(CFLAGS) -c pfx_casadi.c -o $@

pfx.o: pfx.c pfx.h pfx_data.h pfx_casadi.h
	$(CC) $(CFLAGS) -c pfx.c -o $@

libpfx.so: pfx.o pfx_casadi.o
	$(CC) -shared -o $@ pfx.o pfx_casadi.o -lm

libpfx.a: pfx.o pfx_casadi.o
	ar rcs $@ pfx.o pfx_casadi.o

example: main.c pfx.h pfx_data.h libpfx.a
	$(CC) $(CFLAGS) main.c libpfx.a -lm -o $@

clean:
	rm -f *.o libpfx.so libpfx.a example

.PHONY: all clean
