"""`brickwork peer ur --host 127.0.0.x`: a fake UR10e controller in the foreground."""

from __future__ import annotations

import ipaddress

import typer


def register(app: typer.Typer) -> None:
    @app.command("ur")
    def ur(
        host: str = typer.Option(..., help="Loopback address to serve on (UR ports are fixed)."),
        time_scale: float = typer.Option(1.0, help="Simulated seconds per wall second."),
        unlock_delay: float = typer.Option(
            5.0, help="Seconds after a protective stop before it may be unlocked."
        ),
        contact_input: int = typer.Option(0, help="Standard digital input of the contact switch."),
    ) -> None:
        """Fake UR controller: RTDE 30004, dashboard 29999, script 30003, control 30100."""
        try:
            addr = ipaddress.ip_address(host)
        except ValueError:
            typer.echo(f"error: --host {host!r} is not an IP address", err=True)
            raise typer.Exit(2) from None
        if not addr.is_loopback:
            typer.echo(f"error: --host {host} is not a loopback address", err=True)
            raise typer.Exit(2)
        if time_scale <= 0:
            typer.echo(f"error: --time-scale must be > 0, got {time_scale:g}", err=True)
            raise typer.Exit(2)
        if not 0 <= contact_input <= 7:
            typer.echo(f"error: --contact-input must be 0..7, got {contact_input}", err=True)
            raise typer.Exit(2)
        from drivers.ur.fake_main import main

        args = ["--host", host, "--time-scale", str(time_scale)]
        args += ["--unlock-delay", str(unlock_delay), "--contact-input", str(contact_input)]
        code = main(args)
        if code:
            raise typer.Exit(code)
