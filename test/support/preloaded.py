"""Scripts run as ``python SCRIPT ARGS`` runs them, without paying the imports each time.

:class:`Preloaded` starts one Python process that imports the heavy libraries (numpy, scipy,
cvxpy, the planner, rclpy: about 1.7 s of CPU) and then forks once per script: the child gets
its own memory, working directory, environment, standard streams and exit status and runs the
script as ``__main__`` (``runpy``), as the interpreter would. A script therefore pays only
for its own work. The server holds no threads when it forks (checked), and nothing of ROS is
initialised in it: a child's ``ROS_DOMAIN_ID`` is read when the child initialises rclpy.
"""
import json
import os
import select
import signal
import subprocess
import sys

# imported once by the server; whatever a script imports beyond these it imports itself
PRELOAD = ('numpy', 'scipy.sparse', 'scipy.optimize', 'yaml', 'cvxpy', 'clarabel', 'highspy',
           'lap_planner.cli', 'lap_planner.optimizer', 'lap_planner.verification',
           'lap_planner.ros.node')

_SERVER = r'''
import atexit, json, os, runpy, sys, threading, traceback
for name in sys.argv[1:]:
    __import__(name)
assert threading.active_count() == 1, 'preloading started threads: forking is not safe'
reply = os.fdopen(os.dup(1), 'w')
os.dup2(2, 1)                                 # the server's own prints go to its stderr


def run(req):
    os.setpgid(0, 0)                           # the script and its children: one group
    os.chdir(req['cwd'])
    os.environ.clear()
    os.environ.update(req['env'])
    null = os.open(os.devnull, os.O_RDONLY)
    os.dup2(null, 0)
    for fd, path in ((1, req['stdout']), (2, req['stderr'])):
        os.dup2(os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644), fd)
    sys.argv = [req['script'], *req['args']]
    sys.path[0] = os.path.dirname(req['script'])
    code = 0
    try:
        runpy.run_path(req['script'], run_name='__main__')
    except SystemExit as exc:                  # what the interpreter makes of sys.exit(x)
        if exc.code is None or isinstance(exc.code, int):
            code = exc.code or 0
        else:
            print(exc.code, file=sys.stderr)
            code = 1
    except BaseException:
        traceback.print_exc()
        code = 1
    atexit._run_exitfuncs()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


for line in sys.stdin:
    req = json.loads(line)
    sys.stdout.flush()
    sys.stderr.flush()
    pid = os.fork()
    if pid == 0:
        reply.close()
        run(req)
    reply.write(f'{pid}\n')
    reply.flush()
    _, status = os.waitpid(pid, 0)
    reply.write(f'{os.waitstatus_to_exitcode(status)}\n')
    reply.flush()
'''


class Preloaded:
    """The forking server; :meth:`run` runs one script and returns its exit status and
    standard output and error (as text)."""

    def __init__(self, env, modules=PRELOAD):
        self.proc = subprocess.Popen([sys.executable, '-c', _SERVER, *modules], env=env,
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE, bufsize=0)

    def run(self, script, args, cwd, env, out_dir, timeout):
        out, err = os.path.join(out_dir, 'stdout'), os.path.join(out_dir, 'stderr')
        req = dict(script=str(script), args=list(args), cwd=str(cwd), env=dict(env),
                   stdout=out, stderr=err)
        self.proc.stdin.write((json.dumps(req) + '\n').encode())
        pid = int(self._line(600))            # the first waits for the preloading
        try:
            code = int(self._line(timeout))
        except TimeoutError:
            os.killpg(pid, signal.SIGKILL)
            code = int(self._line(60))
        with open(out) as f_out, open(err) as f_err:
            return code, f_out.read(), f_err.read()

    def _line(self, timeout):
        """One line of the server's replies, read unbuffered (so select sees all of it)."""
        fd, line = self.proc.stdout.fileno(), b''
        while not line.endswith(b'\n'):
            if not select.select([fd], [], [], timeout)[0]:
                raise TimeoutError
            byte = os.read(fd, 1)
            if not byte:
                raise RuntimeError(f'the preloaded server exited ({self.proc.wait()})')
            line += byte
        return line

    def close(self):
        self.proc.stdin.close()
        try:
            self.proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
