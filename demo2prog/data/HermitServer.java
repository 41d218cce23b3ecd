// A warm HermiT for demo2prog's batch builds (demo2prog/reasoner_jvm.py).
//
// Starting a JVM and loading HermiT costs more than classifying a demonstration's
// knowledge base, so a build worker keeps one of these running and sends it the same
// command lines owlready2 would run with `java ... CommandLine ARGS`.
//
// Protocol, one request at a time: the request is one line on standard input, the
// CommandLine arguments separated by tabs. The answer on standard output is a header
// line "ok N" or "failed N" followed by N bytes of UTF-8: everything CommandLine printed
// on its standard output and error, and for "failed" the exception it threw, as the
// JVM would have printed it. End of input ends the server.

import java.io.BufferedReader;
import java.io.ByteArrayOutputStream;
import java.io.FileDescriptor;
import java.io.FileOutputStream;
import java.io.IOException;
import java.io.InputStreamReader;
import java.io.PrintStream;
import java.nio.charset.StandardCharsets;

import org.semanticweb.HermiT.cli.CommandLine;

public final class HermitServer {
    public static void main(String[] ignored) throws IOException {
        PrintStream answers = new PrintStream(new FileOutputStream(FileDescriptor.out), false, StandardCharsets.UTF_8);
        BufferedReader requests = new BufferedReader(new InputStreamReader(System.in, StandardCharsets.UTF_8));
        String request;
        while ((request = requests.readLine()) != null) {
            ByteArrayOutputStream printed = new ByteArrayOutputStream();
            String status = run(request.split("\t"), printed);
            byte[] body = printed.toByteArray();
            answers.print(status + " " + body.length + "\n");
            answers.write(body);
            answers.flush();
        }
    }

    private static String run(String[] arguments, ByteArrayOutputStream printed) {
        PrintStream standardOut = System.out, standardError = System.err;
        PrintStream capture = new PrintStream(printed, true, StandardCharsets.UTF_8);
        System.setOut(capture);
        System.setErr(capture);
        try {
            CommandLine.main(arguments);
            return "ok";
        } catch (Throwable thrown) {
            capture.print("Exception in thread \"main\" ");
            thrown.printStackTrace(capture);
            return "failed";
        } finally {
            capture.flush();
            System.setOut(standardOut);
            System.setErr(standardError);
        }
    }
}
