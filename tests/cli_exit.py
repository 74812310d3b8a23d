"""The CLI's user-error contract in tests: exit status 2 and a message on stderr."""
import pytest

from agents.cli import main


def exit2(argv, capsys) -> str:
    """Run ``ftform ARGV``; assert it exits 2 and return its stderr."""
    with pytest.raises(SystemExit) as e:
        main(argv)
    err = capsys.readouterr().err
    assert e.value.code == 2, err
    return err
